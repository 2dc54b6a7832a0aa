"""Velocity consensus, as examples/consensus.rs: each agent steers towards the mean
perceived velocity of its neighbours within r,

    u = sat(gain * (mean(v_j) - v), u_max),

with whole numpy arrays, once per step.

    swarmrt-py --law examples/python/consensus.py run nominal-fda
"""

import numpy as np


class Consensus:
    name = "consensus-py"
    params = {
        "gain": {
            "default": 1.0,
            "min": 0.0,
            "max": 20.0,
            "about": "how hard an agent steers towards its neighbours' mean velocity (1/s)",
        },
    }
    reads = ["r", "u_max"]

    def __init__(self, agent, params):
        self.gain = params["gain"]

    def control(self, me, others):
        if len(others) == 0:
            return (0.0, 0.0, 0.0)
        offsets = others.p - me.p
        near = np.einsum("ij,ij->i", offsets, offsets) <= me.params.r ** 2
        if not near.any():
            return (0.0, 0.0, 0.0)
        cmd = self.gain * (others.v[near].mean(axis=0) - me.v)
        return sat(cmd, me.params.u_max)


def sat(x, m):
    """The paper's smooth saturation: m tanh(|x| / m) x / |x|."""
    n = float(np.sqrt(x @ x))
    if n == 0.0:
        return (0.0, 0.0, 0.0)
    return m * np.tanh(n / m) * (x / n)
