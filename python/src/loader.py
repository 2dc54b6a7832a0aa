"""swarmrt-py's side in Python: loads a law file, checks its class, and holds what
each call hands the law. Embedded in the swarmrt-py binary (src/loader.py)."""

import importlib.util
import inspect
import math
import os
import sys
import traceback

# The fields of the scenario's [params] a law may say it reads.
PARAMS_FIELDS = ("r", "delta", "theta", "t_ph", "tau", "v_max", "u_max")
# The keys of one entry of a law's `params`.
SPEC_KEYS = ("default", "min", "max", "about")


class LawError(Exception):
    """A law file that cannot run, said in one line (with file and line)."""


class Me:
    """The agent itself at one step: its id, the step and its time, its own state as
    the law uses it, and its [params]."""

    __slots__ = ("id", "step", "t", "dt", "p", "v", "p_true", "params", "neighbors")


class Others:
    """The other agents it perceives, one row each in ascending id order."""

    __slots__ = ("id", "p", "v", "u", "p_true", "age")

    def __len__(self):
        return len(self.id)


class Params:
    """The agent's [params]: the scenario's model parameters."""

    __slots__ = PARAMS_FIELDS


def where(path, error):
    """`FILE:LINE` of the innermost frame of `error` in the law file (the file alone if
    none is)."""
    line = None
    for frame in traceback.extract_tb(error.__traceback__):
        if os.path.abspath(frame.filename) == path:
            line = frame.lineno
    return f"{path}:{line}" if line else path


def one_line(error):
    """The exception's type and message, on one line."""
    text = " ".join(str(error).split())
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def format_error(error, tb):
    """The whole traceback of an exception raised in a law, as Python prints it."""
    return "".join(traceback.format_exception(type(error), error, tb)).rstrip()


def load(path, class_name):
    """Loads the law of file `path` (the class `class_name`, or its one class with a
    `control` method): what swarmrt needs of it."""
    path = os.path.abspath(path)
    if not os.path.isfile(path):
        raise LawError(f"--law {path}: no such file")
    stem = os.path.splitext(os.path.basename(path))[0]
    spec = importlib.util.spec_from_file_location(stem, path)
    if spec is None or spec.loader is None:
        raise LawError(f"--law {path}: not a Python file (it must end in .py)")
    module = importlib.util.module_from_spec(spec)
    sys.modules[stem] = module
    # A law may import modules beside it.
    sys.path.insert(0, os.path.dirname(path))
    try:
        spec.loader.exec_module(module)
    except SyntaxError as e:
        raise LawError(f"{e.filename}:{e.lineno}: SyntaxError: {e.msg}") from None
    except Exception as e:
        raise LawError(f"{where(path, e)}: importing it raised {one_line(e)}") from None
    cls = find_class(module, path, class_name)
    line = class_line(cls, path)
    name = getattr(cls, "name", stem)
    if not isinstance(name, str) or not name or not name.replace("-", "").replace("_", "").isalnum():
        raise LawError(f"{line}: {cls.__name__}.name = {name!r}: must be a word of letters, digits, - and _")
    if name == "flocking":
        raise LawError(f"{line}: {cls.__name__}.name = 'flocking' is the built-in law's name: choose another")
    return {
        "cls": cls,
        "name": name,
        "params": read_params(cls, line),
        "reads": read_reads(cls, line),
        "where": line,
        "plain_init": cls.__init__ is object.__init__,
    }


def find_class(module, path, class_name):
    if class_name:
        cls = getattr(module, class_name, None)
        if not inspect.isclass(cls):
            raise LawError(f"{path}: has no class {class_name}")
        if not callable(getattr(cls, "control", None)):
            raise LawError(f"{class_line(cls, path)}: class {class_name} has no control(self, me, others) method")
        return cls
    laws = [
        v for v in vars(module).values()
        if inspect.isclass(v) and v.__module__ == module.__name__ and callable(getattr(v, "control", None))
    ]
    if not laws:
        raise LawError(f"{path}: no class with a control(self, me, others) method (a law is a class with one)")
    if len(laws) > 1:
        names = ", ".join(c.__name__ for c in laws)
        raise LawError(f"{path}: {len(laws)} classes have a control method ({names}): name one with --law {path}:CLASS")
    return laws[0]


def class_line(cls, path):
    try:
        return f"{path}:{inspect.getsourcelines(cls)[1]}"
    except (OSError, TypeError):
        return path


def read_params(cls, line):
    """The law's `params`: name -> {default, min, max, about}, each one checked."""
    declared = getattr(cls, "params", {})
    if not isinstance(declared, dict):
        raise LawError(f"{line}: {cls.__name__}.params must be a dict of name -> {{default, min, max, about}}")
    out = []
    for name, spec in declared.items():
        at = f"{line}: {cls.__name__}.params[{name!r}]"
        if not isinstance(name, str) or not name.isidentifier():
            raise LawError(f"{at}: a parameter's name must be an identifier")
        if not isinstance(spec, dict):
            raise LawError(f"{at} must be a dict with {', '.join(SPEC_KEYS)}")
        for key in SPEC_KEYS:
            if key not in spec:
                raise LawError(f"{at} has no `{key}` (a parameter needs {', '.join(SPEC_KEYS)})")
        unknown = sorted(set(spec) - set(SPEC_KEYS))
        if unknown:
            raise LawError(f"{at} has `{unknown[0]}`, which is not one of {', '.join(SPEC_KEYS)}")
        values = []
        for key in ("default", "min", "max"):
            v = spec[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise LawError(f"{at}['{key}'] = {v!r}: must be a finite number")
            values.append(float(v))
        default, lo, hi = values
        if not lo <= hi:
            raise LawError(f"{at}: min = {lo:g} is above max = {hi:g}")
        if not lo <= default <= hi:
            raise LawError(f"{at}['default'] = {default:g}: must be in [{lo:g}, {hi:g}]")
        if not isinstance(spec["about"], str) or not spec["about"].strip():
            raise LawError(f"{at}['about'] must say what the parameter does")
        out.append((name, default, lo, hi, " ".join(spec["about"].split())))
    return out


def read_reads(cls, line):
    """The [params] fields the law says it reads (None: it did not say)."""
    reads = getattr(cls, "reads", None)
    if reads is None:
        return None
    if isinstance(reads, str) or not all(isinstance(f, str) for f in reads):
        raise LawError(f"{line}: {cls.__name__}.reads must be a list of [params] field names")
    for f in reads:
        if f not in PARAMS_FIELDS:
            raise LawError(f"{line}: {cls.__name__}.reads names `{f}`, which is not one of {', '.join(PARAMS_FIELDS)}")
    return list(reads)


def make(law, agent, params):
    """Agent `agent`'s instance of the law, with its parameters."""
    if law["plain_init"]:
        return law["cls"]()
    return law["cls"](agent, dict(params))


def new_views(agent):
    """The objects handed to each call of one agent's law, made once."""
    me = Me()
    me.id = agent
    return me, Others()


def set_params(me, dt, neighbors, *values):
    """Sets what stays the same over a run: dt, which positions decide the
    neighbourhood ("perceived" or "true"), and the agent's [params] (in the order of
    PARAMS_FIELDS)."""
    me.dt = dt
    me.neighbors = neighbors
    p = Params()
    for f, v in zip(PARAMS_FIELDS, values):
        setattr(p, f, v)
    me.params = p
