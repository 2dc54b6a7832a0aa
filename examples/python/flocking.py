"""The paper's flocking law (FDA flocking, Jond & Saska; reactive when theta = 0), in
plain Python, operation for operation as swarmrt's Rust law (agents/src/controller.rs)
computes it, so that its runs give the Rust law's trajectory bit for bit:

    u_cmd = sum psi_ij (p_j - p_i) + (1 - theta) phi sum (v_j - v_i)
            + theta phi sum (v_pred_j - v_i),
    psi_ij = 1 - delta |N_i| / |p_j - p_i|,  phi = 1 / |N_i|,
    v_pred_j = sat(v_j + t_ph u_j, v_max),   u = sat(u_cmd, u_max).

Python floats are IEEE doubles and math.sqrt and math.tanh are the C library's, as
Rust's are; what must match is the order: sums in ascending id order, x*x + y*y + z*z
for a squared length, and each product grouped as the Rust law groups it.

    swarmrt-py --law examples/python/flocking.py simulate perturbed-fda
"""

import math


class Flocking:
    name = "flocking-py"
    reads = ["r", "delta", "theta", "t_ph", "v_max", "u_max"]

    def control(self, me, others):
        par = me.params
        px, py, pz = me.p.tolist()
        vx, vy, vz = me.v.tolist()
        # Which positions decide the neighbourhood: the perceived ones, or (under the
        # neighbors = "true" reading) the true ones.
        if me.neighbors == "true":
            fx, fy, fz = me.p_true.tolist()
            decide = others.p_true.tolist()
        else:
            fx, fy, fz = px, py, pz
            decide = others.p.tolist()
        ps = others.p.tolist()
        vs = others.v.tolist()
        us = others.u.tolist()
        near = []
        for k, (x, y, z) in enumerate(decide):
            dx, dy, dz = x - fx, y - fy, z - fz
            if math.sqrt(dx * dx + dy * dy + dz * dz) <= par.r:
                near.append(k)
        if not near:
            return (0.0, 0.0, 0.0)
        size = float(len(near))
        phi = 1.0 / size
        cx = cy = cz = 0.0
        ax = ay = az = 0.0
        qx = qy = qz = 0.0
        for k in near:
            ox, oy, oz = ps[k][0] - px, ps[k][1] - py, ps[k][2] - pz
            dist = math.sqrt(ox * ox + oy * oy + oz * oz)
            if dist > 0.0:
                psi = 1.0 - par.delta * size / dist
                cx, cy, cz = cx + psi * ox, cy + psi * oy, cz + psi * oz
            jx, jy, jz = vs[k]
            ax, ay, az = ax + (jx - vx), ay + (jy - vy), az + (jz - vz)
            if par.theta != 0.0:
                wx, wy, wz = us[k]
                ex, ey, ez = sat(jx + par.t_ph * wx, jy + par.t_ph * wy, jz + par.t_ph * wz, par.v_max)
                qx, qy, qz = qx + (ex - vx), qy + (ey - vy), qz + (ez - vz)
        theta = par.theta
        a = (1.0 - theta) * phi
        b = theta * phi
        return sat(cx + a * ax + b * qx, cy + a * ay + b * qy, cz + a * az + b * qz, par.u_max)


def sat(x, y, z, m):
    """sat(x, m) = m tanh(|x| / m) x / |x|, and 0 at 0 (the paper's eq. 2)."""
    n = math.sqrt(x * x + y * y + z * z)
    if n == 0.0:
        return (0.0, 0.0, 0.0)
    k = m * math.tanh(n / m)
    return (k * (x / n), k * (y / n), k * (z / n))
