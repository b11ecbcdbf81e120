"""The cue registry: every cue is one registered class, and the likelihood sums them.

A cue is a frozen dataclass deriving from :class:`Cue`, registered with
:func:`register`. It declares

- its ``name`` (its conf/cues key: ``name: 1.0`` sets its weight, ``name: {weight:
  1.0, knob: ...}`` sets any knob; ``flat`` maps the older flat keys such as
  ``dual_method`` to its knobs);
- its settings, as its dataclass fields (``weight`` first; 0 turns it off),
  checked once where they enter (:func:`parse_cue`: the check a field declares
  with ``torchhmc.field_checks.checked``, else one from its default's type,
  :func:`knob_rule`);
- the observation layers it needs (:meth:`Cue.layers`, names in
  torchhmc.observe.observation.LAYERS), which the tracker asks the observer for;
- the kernel reads it needs (:meth:`Cue.reads`, a :class:`Reads`: the interior
  sample points read under a named image layer -> seen, hits, covered; the
  outline points read under a named image layer -> edge_strength, edge_count;
  the named skin points projected), which the likelihood groups into as few
  kernel calls as it can (cues/counts.py: the backends read layers by name and
  know no cue);
- its cost (:meth:`Cue.cost`) from those reads, in [0, 1], through a
  :class:`Block`.

An image cue is then one module and one conf entry; nothing in likelihood.py
or in a backend names it (docs/architecture.md, "Cues: registered objects over the
kernel's reads").
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import MISSING, Field, dataclass, fields
from typing import TYPE_CHECKING, Any, ClassVar

import torch

from torchhmc.body.geometry import ProjectedAxes, project_axes
from torchhmc.errors import InputError
from torchhmc.field_checks import Check, boolean, check, integer, number, rule_of

if TYPE_CHECKING:
    from torchhmc.body.model import Kinematics
    from torchhmc.cues.counts import SampleCounts
    from torchhmc.cues.likelihood import Likelihood, PreparedObservation


#: The modules of the built-in cues, imported (so registered) on the registry's first use.
BUILTIN_MODULES = (
    "torchhmc.cues.silhouette",
    "torchhmc.cues.dual",
    "torchhmc.cues.skin",
    "torchhmc.cues.edges",
)


@dataclass(frozen=True)
class Reads:
    """The kernel reads a cue needs: ``interior``, the image layer read under the
    cones' interior sample points (None: none); ``outline``, the image layer read
    under the cones' outline points (None: none), ``outline_points`` of them per
    side of each cone; ``skin``, the model's named skin points projected into
    every camera."""

    interior: str | None = None
    outline: str | None = None
    outline_points: int = 6  # per side of each cone (cues.edges.outline_points)
    skin: bool = False


@dataclass(frozen=True)
class Cue:
    """A cue's settings and behaviour; subclasses are frozen dataclasses whose fields
    are the knobs (every one with a default), ``weight`` the first."""

    name: ClassVar[str] = ""
    #: flat conf/cues keys (the forms the shipped files use) -> this cue's knobs
    flat: ClassVar[dict[str, str]] = {}
    weight: float = 0.0

    @property
    def active(self) -> bool:
        """Whether it scores at all (weight > 0)."""
        return self.weight > 0

    def layers(self) -> frozenset[str]:
        """The observation layers it needs (names of
        torchhmc.observe.observation.LAYERS, or a custom observer's)."""
        return frozenset()

    def reads(self) -> Reads:
        """The kernel reads its cost takes."""
        return Reads()

    def cost(self, block: Block) -> torch.Tensor:
        """Its cost (n,) in [0, 1] for the block's poses (0: fully explained)."""
        raise NotImplementedError

    def check(self, source: str, key: Mapping[str, str]) -> None:
        """Checks across knobs, after each knob's own; ``key`` names each knob as
        the user wrote it (``cues.dual_method`` or ``cues.dual.method``)."""


_REGISTRY: dict[str, type[Cue]] = {}
_loaded = False


def register(cls: type[Cue]) -> type[Cue]:
    """Class decorator: adds the cue ``cls`` under ``cls.name`` (a name taken twice
    is a ValueError: one cue per name)."""
    if not cls.name or (cls.name in _REGISTRY and _REGISTRY[cls.name] is not cls):
        raise ValueError(f"cue {cls.name!r}: empty or registered already")
    _REGISTRY[cls.name] = cls
    return cls


def unregister(name: str) -> None:
    """Removes the cue ``name`` (tests that register a cue of their own)."""
    _REGISTRY.pop(name, None)


@contextmanager
def registered(cls: type[Cue]) -> Iterator[type[Cue]]:
    """``cls`` registered for the ``with`` block only."""
    register(cls)
    try:
        yield cls
    finally:
        unregister(cls.name)


def cue_types() -> dict[str, type[Cue]]:
    """Every registered cue by name, the built-in ones first in their order."""
    global _loaded
    if not _loaded:
        _loaded = True
        for module in BUILTIN_MODULES:
            importlib.import_module(module)
    # The built-in cues in BUILTIN_MODULES' order whatever imported them first (the
    # likelihood sums in this order: the same sum, term by term), then the others as
    # they were registered.
    builtin = {module: i for i, module in enumerate(BUILTIN_MODULES)}
    names = sorted(_REGISTRY, key=lambda n: builtin.get(_REGISTRY[n].__module__, len(builtin)))
    return {name: _REGISTRY[name] for name in names}


def default_cues() -> tuple[Cue, ...]:
    """Every registered cue with its default settings."""
    return tuple(cls() for cls in cue_types().values())


def knob_rule(spec: Field[Any]) -> Check:
    """A knob's check: the one its field declares (``checked(...)``, torchhmc.field_checks),
    else one from its default's type: true/false for a bool, an integer >= 1 for an
    int, a number >= 0 for a float (a weight)."""
    rule = rule_of(spec)
    if rule is not None:
        return rule
    default = spec.default if spec.default is not MISSING else spec.default_factory()
    if type(default) is bool:
        return boolean()
    return integer(minimum=1) if isinstance(default, int) else number(minimum=0)


def check_value(spec: Field[Any], value: Any, source: str, key: str) -> Any:
    """A knob's value checked by its :func:`knob_rule`, in the field's type; a bad one
    is an InputError naming ``key``."""
    rule = knob_rule(spec)
    return check(rule, rule.coerce(value), source, key)


def parse_cue(cls: type[Cue], given: Mapping[str, tuple[Any, str]], source: str) -> Cue:
    """The cue ``cls`` from ``given``: knob -> (value, the key the user wrote),
    every knob checked (:func:`check_value`) and then the cue's own
    :meth:`Cue.check`."""
    known = {f.name: f for f in fields(cls)}
    values, keys = {}, {name: f"cues.{cls.name}.{name}" for name in known}
    for knob, (value, key) in given.items():
        if knob not in known:
            raise InputError(source, key, f"unknown knob, expected one of {list(known)}")
        values[knob] = check_value(known[knob], value, source, key)
        keys[knob] = key
    cue = cls(**values)
    cue.check(source, keys)
    return cue


class Block:
    """One block of poses being scored: the kernel's reads that the active cues asked
    for, and the torch-side geometry (forward kinematics, projected axes) made on
    first use and shared by every cue that needs it."""

    def __init__(
        self,
        likelihood: Likelihood,
        poses: torch.Tensor,
        obs: PreparedObservation,
        partition: int,
        calls: Mapping[tuple[str, Any], SampleCounts],
    ) -> None:
        """poses: (n, D) radians and metres; partition: the scored partition index;
        calls: the kernel's counts by ("interior", layer), ("outline", (layer,
        points)) and ("skin", None)."""
        self.likelihood, self.poses, self.obs, self.partition = likelihood, poses, obs, partition
        self._calls = calls
        self._kin: Kinematics | None = None
        self._axes: ProjectedAxes | None = None

    def interior(self, layer: str) -> SampleCounts:
        """The counts whose seen, hits, covered read ``layer`` under the sample points."""
        return self._calls[("interior", layer)]

    def outline(self, layer: str, points: int) -> SampleCounts:
        """The counts whose edge_strength, edge_count read ``layer`` under ``points``
        outline points per cone side."""
        return self._calls[("outline", (layer, points))]

    def skin(self) -> SampleCounts:
        """The counts whose skin_pixels (n, C, P', 2) and skin_depth (n, C, P') hold the
        partition's skin points."""
        return self._calls[("skin", None)]

    @property
    def kin(self) -> Kinematics:
        """Forward kinematics of the poses, computed once per block."""
        if self._kin is None:
            self._kin = self.likelihood.model.forward(self.poses)
        return self._kin

    @property
    def axes(self) -> ProjectedAxes:
        """The scored segments' projected axes, computed once per block."""
        if self._axes is None:
            lik = self.likelihood
            self._axes = project_axes(lik.model, self.kin, lik.rig, lik.segments(self.partition))
        return self._axes
