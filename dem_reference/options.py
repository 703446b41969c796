"""An engine's own options: a frozen dataclass whose fields say their help text, their check
and any short command-line name, and the command-line flags every CLI builds from them.

Each registered engine gets ``--<engine>-<field>`` for each of its fields (``--yade-damping``),
a field may add a short name that engines share (``--np``, ``--native-vtk-every``), and
``--engine-option ENGINE.FIELD=VALUE`` reaches any field. No CLI names an engine or a field:
a new engine's options appear in every ``--help`` by its registry line alone.
"""
from __future__ import annotations

import argparse
import dataclasses
import math

from .protocol import ProtocolError


class RequestError(ProtocolError):
    """A scene, protocol or option this engine cannot run (found before any work)."""


def option(default, help: str, check=None, aliases: tuple = ()):
    """A field of an engine's options: its default, one line of help, ``check(name, value)``
    (raises RequestError), and short command-line names shared by the engines that declare them."""
    return dataclasses.field(default=default, metadata=dict(help=help, check=check, aliases=tuple(aliases)))


def _real(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def fraction(what: str):
    """A check: a number in [0, 1) (``what`` says what it is in the message)."""
    def check(name, v):
        if not (_real(v) and 0.0 <= v < 1.0):
            raise RequestError(f"{name} ({what}) must be in [0, 1), got {v!r}")
    return check


def between(low, high, what: str):
    """A check: a number in [low, high]."""
    def check(name, v):
        if not (_real(v) and low <= v <= high):
            raise RequestError(f"{name} must be in [{low:g}, {high:g}] {what}, got {v!r}")
    return check


def non_negative(name, v):
    if not (_real(v) and v >= 0):
        raise RequestError(f"{name} must be >= 0, got {v!r}")


def open_interval(low, high, what: str):
    def check(name, v):
        if not (_real(v) and low < v < high):
            raise RequestError(f"{name} must be in ({low:g}, {high:g}) {what}, got {v!r}")
    return check


def whole(low, what: str = ""):
    """A check: an integer >= low."""
    def check(name, v):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or int(v) != v or v < low:
            label = f"{name} ({what})" if what else name
            raise RequestError(f"{label} must be an integer >= {low}, got {v!r}")
    return check


@dataclasses.dataclass(frozen=True)
class EngineOptions:
    """What every engine can be asked for; an engine's own options subclass this."""

    vtk_every: int = option(0, "also write the engine's own VTK files every this many history intervals "
                               "(0: none)", whole(0, "history intervals"), aliases=("--native-vtk-every",))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            check = f.metadata.get("check")
            if check is not None:
                check(f.name, getattr(self, f.name))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **kw):
        return dataclasses.replace(self, **kw)


def make_options(engine, **given):
    """``engine``'s options from keyword values (None: the default); RequestError for a field the
    engine does not have."""
    fields = {f.name for f in dataclasses.fields(engine.Options)}
    extra = sorted(k for k, v in given.items() if k not in fields and v is not None)
    if extra:
        raise RequestError(f"{', '.join(extra)}: not an option of {engine.title} (its options: "
                           f"{', '.join(sorted(fields)) or 'none'})")
    return engine.Options(**{k: v for k, v in given.items() if v is not None})


def _flag(engine_name, field_name):
    return f"--{engine_name}-{field_name.replace('_', '-')}"


def _dest(engine_name, field_name):
    return f"opt__{engine_name}__{field_name}"


def _type(f):
    t = f.type if isinstance(f.type, type) else {"int": int, "float": float, "str": str, "bool": bool}.get(f.type)
    return t if t in (int, float, str) else float


def add_option_args(parser: argparse.ArgumentParser, engines: dict, only=None):
    """The engines' option flags on ``parser`` (``only``: one engine's name, for a command that
    runs one engine)."""
    g = parser.add_argument_group("engine options (default: each engine's own)")
    aliases: dict = {}
    for name, eng in engines.items():
        if only is not None and name != only:
            continue
        for f in dataclasses.fields(eng.Options):
            g.add_argument(_flag(name, f.name), dest=_dest(name, f.name), type=_type(f), default=argparse.SUPPRESS,
                           metavar=_type(f).__name__.upper(),
                           help=f"{eng.title}: {f.metadata.get('help', f.name)} (default: {f.default!r})")
            for a in f.metadata.get("aliases", ()):
                aliases.setdefault(a, []).append((name, f))
    for a, owners in aliases.items():
        titles = ", ".join(engines[n].title for n, _ in owners)
        f = owners[0][1]
        g.add_argument(a, dest="alias__" + a.lstrip("-").replace("-", "_"), type=_type(f), default=argparse.SUPPRESS,
                       metavar=_type(f).__name__.upper(),
                       help=f"{f.metadata.get('help', f.name)} ({titles}; sets {', '.join(_flag(n, ff.name) for n, ff in owners)})")
    g.add_argument("--engine-option", action="append", default=argparse.SUPPRESS, metavar="ENGINE.FIELD=VALUE",
                   help="any engine option by name, e.g. " + (", ".join(
                       f"{n}.{dataclasses.fields(e.Options)[-1].name}=..." for n, e in engines.items()
                       if dataclasses.fields(e.Options)) or "none"))


def options_from_args(args, engines: dict, selected) -> dict:
    """``{engine name: Options}`` for the ``selected`` engines from parsed flags; RequestError for
    an option given to an engine that is not selected, or not its own."""
    given = {n: {} for n in engines}
    for name, eng in engines.items():
        for f in dataclasses.fields(eng.Options):
            v = getattr(args, _dest(name, f.name), None)
            if v is not None:
                given[name][f.name] = v
            for a in f.metadata.get("aliases", ()):
                v = getattr(args, "alias__" + a.lstrip("-").replace("-", "_"), None)
                if v is not None and (name in selected or not any(
                        a in ff.metadata.get("aliases", ()) for n in selected
                        for ff in dataclasses.fields(engines[n].Options))):
                    given[name].setdefault(f.name, v)
    for item in getattr(args, "engine_option", []) or []:
        key, sep, value = item.partition("=")
        name, dot, field = key.strip().partition(".")
        if not (sep and dot) or name not in engines:
            raise RequestError(f"--engine-option must be ENGINE.FIELD=VALUE with ENGINE one of {sorted(engines)}, "
                               f"got {item!r}")
        fields = {f.name: f for f in dataclasses.fields(engines[name].Options)}
        if field not in fields:
            raise RequestError(f"{field}: not an option of {engines[name].title} (its options: "
                               f"{', '.join(sorted(fields)) or 'none'})")
        try:
            given[name][field] = _type(fields[field])(value)
        except ValueError:
            raise RequestError(f"--engine-option {item!r}: {field} must be a {_type(fields[field]).__name__}") from None
    for name, opts in given.items():
        if name not in selected and opts:
            raise RequestError(f"{', '.join(opts)}: an option of {engines[name].title}, which is not among the "
                               "engines")
    return {n: make_options(engines[n], **given[n]) for n in selected}
