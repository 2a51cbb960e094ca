"""``RunSpec``: one ``bench run``, declared once. Each field's metadata (``flag``) says what the rest is
derived from: the ``bench run`` flag (type, default, help), the suite key (``suite=True``) and the
checks of ``RunSpec.validate`` (bounds, choices from ``walkbench.simulation.vocabulary``).

``run_flags()`` lists the fields with that metadata, in declaration order; the CLI builds its
arguments from it, the suite loader its keys and their types, and ``from_flags`` a spec from
parsed values, so a new field is one line here and reaches all three.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import UnionType
from typing import Any

from walkbench.simulation.arguments import as_path
from walkbench.simulation.errors import ConfigError
from walkbench.simulation.vocabulary import FEATURE_GROUPS, LABEL_SOURCES, PROFILES, TARGET_SETS

#: Upper bounds: beyond them a typo (an extra zero) would run for days or exhaust memory.
MAX_WINDOW = 10_000  # samples (over 5 minutes at 30 Hz)
MAX_WIDTH = 4096
MAX_TRIALS = 100
MAX_EPOCHS = 100_000
MAX_THREADS = 1024
DEVICES = ("auto", "cpu", "cuda")  # the torch estimators' ``device``

_FLAG = "walkbench.flag"  # the metadata key ``flag`` stores its ``Flag`` under


@dataclass(frozen=True)
class Flag:
    """What a ``RunSpec`` field's metadata declares (see ``flag``)."""

    help: str | None = None  # the CLI's help text (None: argparse shows none)
    low: int | None = None  # a whole number in [low, high] ...
    high: int | Callable[[Any], int] | None = None  # ... where high may depend on the spec (the seed's)
    high_text: str | None = None  # how the error message spells a computed high
    choices: tuple[str, ...] = ()  # the names the value must be one of ...
    noun: str | None = None  # ... and what the error message calls it
    suite: bool = False  # a suite key as well as a flag
    option: str | None = None  # the flag's name when it is not the field's (``--param`` for params)
    metavar: str | None = None
    repeatable: bool = False  # KEY=VALUE, repeatable: the values build the field's dict
    key: str | None = None  # the name in suite files and run documents when it is not the field's


def flag(
    *,
    help: str | None = None,  # argparse's word (it shadows the builtin only here)
    low: int | None = None,
    high: int | Callable[[Any], int] | None = None,
    high_text: str | None = None,
    choices: tuple[str, ...] = (),
    noun: str | None = None,
    suite: bool = False,
    option: str | None = None,
    metavar: str | None = None,
    repeatable: bool = False,
    key: str | None = None,
) -> dict[str, Flag]:
    """Field metadata for a ``RunSpec`` field: ``field(default=30, metadata=flag(help=..., low=1))``."""
    return {_FLAG: Flag(help, low, high, high_text, choices, noun, suite, option, metavar, repeatable, key)}


@dataclass(frozen=True)
class RunFlag:
    """One field of ``RunSpec`` as the CLI and suites see it: its name, value type and declaration."""

    name: str
    type: type  # int, str or dict (``None`` may also be allowed: see ``optional``)
    optional: bool  # None is a valid value (the default picks it)
    default: Any  # dataclasses.MISSING for a required field
    declared: Flag

    @property
    def required(self) -> bool:
        return self.default is dataclasses.MISSING

    @property
    def option(self) -> str:
        return f"--{self.declared.option or self.name}"

    @property
    def key(self) -> str:
        """The name in suite files and in a run document's ``spec`` (``label`` for ``label_source``)."""
        return self.declared.key or self.name

    @property
    def dest(self) -> str:
        """The attribute argparse stores the flag's value under."""
        return (self.declared.option or self.name).replace("-", "_")


@dataclass(frozen=True)
class RunSpec:
    """What to train and how; every field is a ``bench run`` flag, and those marked ``suite`` a suite key."""

    estimator: str = field(metadata=flag(help="a name from `bench list`", suite=True))  # registry name
    window: int = field(
        default=30, metadata=flag(help="samples a window (default 30)", low=1, high=MAX_WINDOW, suite=True)
    )  # 30 at 30 Hz: about one second
    width: int = field(
        default=128,
        metadata=flag(help="units a layer, for the networks (default 128)", low=1, high=MAX_WIDTH, suite=True),
    )
    features: str = field(
        default="all",
        metadata=flag(
            help="all, state or forces (default all)", choices=tuple(FEATURE_GROUPS), noun="feature group", suite=True
        ),
    )
    targets: str = field(
        default="both",
        metadata=flag(
            help="both (shared model), slope or compliance", choices=tuple(TARGET_SETS), noun="targets", suite=True
        ),
    )
    label_source: str = field(
        default="hip",
        metadata=flag(
            help="hip (the segment under the hip, the thesis's) or stance (under the stance foot) (default hip)",
            choices=tuple(LABEL_SOURCES),
            noun="label source",
            suite=True,
            option="label",
            key="label",
        ),
    )  # which segment each sample is labelled with: the flag, suite key and document key say ``label``
    trials: int = field(
        default=3,
        metadata=flag(
            help="trials, one seed each; the one with the lowest validation loss is tested (default 3)",
            low=1,
            high=MAX_TRIALS,
            suite=True,
        ),
    )  # seeds seed, seed+1, ...
    seed: int = field(
        default=0,
        metadata=flag(
            help="the first trial's seed; trial k takes seed + k (default 0)",
            low=0,
            high=lambda spec: _max_seed() - (spec.trials - 1),
            high_text="2**32 - trials",
            suite=True,
        ),
    )  # the first trial's seed
    epochs: int | None = field(
        default=None,
        metadata=flag(help="at most this many epochs (default: 40 on paper)", low=1, high=MAX_EPOCHS, suite=True),
    )  # a few on quick
    patience: int | None = field(
        default=None,
        metadata=flag(help="early-stopping patience (default: 10 on paper)", low=1, high=MAX_EPOCHS, suite=True),
    )  # in epochs
    params: dict = field(
        default_factory=dict,
        metadata=flag(
            help="any other hyperparameter, e.g. lr=5e-4 or C=3 (repeatable)",
            option="param",
            metavar="KEY=VALUE",
            repeatable=True,
        ),
    )  # a suite sets them as param.KEY
    profile: str = field(
        default="paper",
        metadata=flag(help="quick or paper (default paper)", choices=tuple(PROFILES), noun="profile"),
    )  # dataset and training budget
    data: str | None = field(
        default=None, metadata=flag(help="a dataset folder (default: the profile's dataset, made or reused)")
    )
    threads: int | None = field(
        default=None,
        metadata=flag(help="torch threads (default: the cores idle when the run starts)", low=1, high=MAX_THREADS),
    )
    device: str | None = field(
        default=None,
        metadata=flag(
            help="auto, cpu or cuda: where the torch estimators train (default auto: a CUDA GPU when torch sees one)",
            choices=DEVICES,
            noun="device",
        ),
    )  # a run setting, as threads
    out: str | None = field(default=None, metadata=flag(help="the run folder (default: in the cache)"))

    def validate(self) -> RunSpec:
        """Check every field's type and range as its metadata declares (``ConfigError`` naming it); returns ``self``."""
        if not isinstance(self.estimator, str) or not self.estimator:
            raise ConfigError(f"estimator must be a name from `bench list`, got {self.estimator!r}")
        if not isinstance(self.params, dict) or not all(isinstance(k, str) for k in self.params):
            raise ConfigError(f"params must map names to values, got {self.params!r}")
        for path_field in ("data", "out"):  # a path or None: a number here fails deep in pathlib otherwise
            value = getattr(self, path_field)
            if value is not None:
                as_path(value, path_field)
        for run_flag in run_flags():
            _check(self, run_flag)
        if self.device == "cuda" and not _cuda_available():
            raise ConfigError("--device cuda: torch sees no CUDA GPU on this machine (use auto or cpu)")
        return self

    def to_dict(self) -> dict[str, Any]:
        """The spec as a run document and a suite file spell it (``label`` for ``label_source``)."""
        keys = {f.name: f.key for f in run_flags()}
        return {keys[name]: value for name, value in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> RunSpec:
        """A spec from ``to_dict``'s spelling; a key this version does not know is left out."""
        names = {f.key: f.name for f in run_flags()}
        return cls(**{names[k]: v for k, v in values.items() if k in names})

    def replace(self, **changes: Any) -> RunSpec:
        return dataclasses.replace(self, **changes)


def _cuda_available() -> bool:
    """Whether torch sees a CUDA GPU (torch imported only when ``cuda`` is asked for)."""
    import torch

    return bool(torch.cuda.is_available())


def _max_seed() -> int:
    from walkbench.simulation.dataset import MAX_SEED  # here, not on import: the CLI builds its flags from this module

    return MAX_SEED


def _check(spec: RunSpec, run_flag: RunFlag) -> None:
    """One field against its declared bounds or choices (None passes where the field is optional)."""
    from walkbench.simulation.dataset import is_whole

    declared, value = run_flag.declared, getattr(spec, run_flag.name)
    if run_flag.optional and value is None:
        return
    if declared.low is not None:
        high = declared.high(spec) if callable(declared.high) else declared.high
        if not is_whole(value) or value < declared.low or (high is not None and value > high):
            shown = declared.high_text or high
            raise ConfigError(f"{run_flag.name} must be a whole number in [{declared.low}, {shown}], got {value!r}")
    if declared.choices and value not in declared.choices:
        raise ConfigError(f"unknown {declared.noun or run_flag.name} {value!r}; known: {', '.join(declared.choices)}")


def _value_type(annotation: Any) -> tuple[type, bool]:
    """``int | None`` -> (int, True); ``int`` -> (int, False)."""
    if isinstance(annotation, UnionType) or typing.get_origin(annotation) is typing.Union:
        kinds = [a for a in typing.get_args(annotation) if a is not type(None)]
        return kinds[0], len(kinds) < len(typing.get_args(annotation))
    return typing.get_origin(annotation) or annotation, False


@functools.cache
def run_flags() -> tuple[RunFlag, ...]:
    """``RunSpec``'s fields with their declarations, in declaration order (the CLI's and the help's)."""
    hints = typing.get_type_hints(RunSpec)
    flags = []
    for f in dataclasses.fields(RunSpec):
        kind, optional = _value_type(hints[f.name])
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        flags.append(RunFlag(f.name, kind, optional, default, f.metadata.get(_FLAG, Flag())))
    return tuple(flags)


def suite_flags() -> tuple[RunFlag, ...]:
    """The fields a suite sets by key (the rest, profile, data, threads and out, the suite command sets)."""
    return tuple(f for f in run_flags() if f.declared.suite)


def from_flags(values: Mapping[str, Any]) -> RunSpec:
    """A spec from parsed flag values (argparse's namespace as a dict): KEY=VALUE lists become dicts."""
    fields: dict[str, Any] = {}
    for run_flag in run_flags():
        value = values[run_flag.dest]
        fields[run_flag.name] = dict(parse_param(p) for p in value) if run_flag.declared.repeatable else value
    return RunSpec(**fields)


#: Booleans as a suite file (TOML) and the parameter errors spell them, beside Python's True and False.
#: ("none" stays a string: ``schedule=none`` names a schedule.)
_WORDS = {"true": True, "false": False}


def parse_param(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` with VALUE read as a Python literal where it is one (1e-3, 5, True, 'x'), and
    ``true`` / ``false`` as a suite file and the parameter errors spell them."""
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise ConfigError(f"--param takes KEY=VALUE, got {text!r}")
    word = raw.strip().lower()
    if word in _WORDS:
        return key.strip(), _WORDS[word]
    try:
        value = ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        value = raw
    return key.strip(), value
