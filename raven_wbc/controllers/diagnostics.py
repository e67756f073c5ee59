"""What a controller reports about one control step: one typed record for every controller.

Every controller returns a :class:`StepDiagnostics` in :attr:`ControlCommand.info`, with the
same fields; a field a controller does not measure is None (the HQP has no consistency gap,
the cascade no levels, a joint hold neither). For code written against the former dicts the
record also reads like a mapping of its measured fields: ``info["levels"]``,
``info.get("eom_residual")`` and ``"consistency_gap" in info`` (a None field is absent), and
:meth:`StepDiagnostics.update` stores keys it does not know in :attr:`extra`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from raven_wbc.core.contact import ContactConstraints, ContactState, foot_force_summary


@dataclass
class StepDiagnostics:
    """Diagnostics of one control step (None: not measured by this controller).

    Attributes:
        step_us: wall time of the step (us), the diagnostics after the command excluded.
        timing_us: where the step went (us): HQP ``model``, ``reference``, ``assembly``,
            ``solve`` and per-level ``levels``.
        phase: ``"flight"`` when the cascade runs its joint PD.
        status: the hierarchy's overall status (HQP).
        levels: per level, a :class:`~raven_wbc.controllers.hqp.LevelResult` (HQP).
        task_errors: per task, its error at the step (task units).
        relaxed: the hard inequalities were relaxed (HQP).
        hard_violation: how far (physical units) when relaxed, else 0 (HQP).
        fallbacks: level solves redone by the exact active-set solver (HQP).
        failed_levels: lower levels no solver finished; the levels above were kept (HQP).
        truncated_levels: lower levels whose step was shortened to keep the hard rows (HQP).
        eom_residual, contact_residual, max_violation, active: the unreduced problem's
            residuals and active rows (HQP with ``verify=True``).
        consistency_gap: the part of the required generalized force the motors cannot
            produce (N or N m; cascade, and HQP with ``verify=True`` from its qddot and tau:
            :func:`~raven_wbc.controllers.nullspace.consistency_gap`).
        qddot_desired: the cascade's accelerations (nv,).
        qddot_realized, acceleration_gap: what the cascade's torques really do (its
            ``diagnostics=True``).
        normal_forces, friction_ratio, point_normal_forces: the contact forces of the
            command (:func:`contact_force_figures`): those the cascade's torques produce
            (``diagnostics=True``), those the HQP plans (``verify=True``).
        torque_excess: largest excess of the command over the controller's envelope (N m;
            cascade, and HQP with ``verify=True``).
        dynamics_error: why the cascade's diagnostic dynamics failed, if it did.
        reference_phase: the reference's phase after the step (``PUSH``...; None for a
            reference without phases and for a joint hold).
        released_contacts: contact elements (``foot.element``) the HQP planned as released
            because no command within its hard limits kept them pushing (None: none).
        extra: anything else a caller attached (:meth:`update` with unknown keys).
    """

    step_us: float | None = None
    timing_us: dict[str, Any] | None = None
    phase: str | None = None
    status: str | None = None
    levels: list[Any] | None = None
    task_errors: dict[str, np.ndarray] | None = None
    relaxed: bool | None = None
    hard_violation: float | None = None
    fallbacks: int | None = None
    failed_levels: list[str] | None = None
    truncated_levels: list[str] | None = None
    eom_residual: float | None = None
    contact_residual: float | None = None
    max_violation: float | None = None
    active: list[str] | None = None
    consistency_gap: float | None = None
    qddot_desired: np.ndarray | None = None
    qddot_realized: np.ndarray | None = None
    acceleration_gap: float | None = None
    normal_forces: list[float] | None = None
    friction_ratio: float | None = None
    point_normal_forces: list[float] | None = None
    torque_excess: float | None = None
    dynamics_error: str | None = None
    reference_phase: str | None = None
    released_contacts: list[str] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The record's fields (``extra`` excluded)."""
        return _FIELD_NAMES if cls is StepDiagnostics else _field_names(cls)

    def update(self, values: Mapping[str, Any] | None = None, /, **more: Any) -> None:
        """Set fields by name; keys that are not fields go to :attr:`extra`."""
        known = _KNOWN if type(self) is StepDiagnostics else frozenset(self.field_names())
        for key, value in ({**values, **more} if values else more).items():
            if key in known:
                setattr(self, key, value)
            else:
                self.extra[key] = value

    # ------------------------------------------------------------------ mapping view
    def __getitem__(self, key: str) -> Any:
        if key in self.extra:
            return self.extra[key]
        value = getattr(self, key, None) if key in self.field_names() else None
        if value is None:
            raise KeyError(key)
        return value

    def get(self, key: str, default: Any = None) -> Any:
        """The measured value of ``key``, or ``default``."""
        try:
            return self[key]
        except KeyError:
            return default

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and self.get(key) is not None

    def __iter__(self) -> Iterator[str]:
        yield from (name for name in self.field_names() if getattr(self, name) is not None)
        yield from self.extra

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def keys(self) -> list[str]:
        """The measured fields and the extra keys."""
        return list(self)


def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(cls) if f.name != "extra")


_FIELD_NAMES = _field_names(StepDiagnostics)
"""The fields of :class:`StepDiagnostics` (read on every tick: computed once)."""
_KNOWN = frozenset(_FIELD_NAMES)


def contact_force_figures(
    constraints: ContactConstraints,
    forces: np.ndarray,
    feet: Iterable[int],
    state: ContactState | None = None,
    mu: float = 0.0,
) -> tuple[list[float], float, list[float]]:
    """The figures of contact row forces that diagnostics report.

    Returns:
        (normal force of each foot in ``feet``, 0 without contact; the largest friction
        ratio |f_t| / f_n of those feet, inf for a tangential force without normal force;
        the normal force of each contact point, the z rows that must push), in N. A sliding
        foot (``state`` given) has |f_t| = mu f_n (:func:`foot_force_summary`).
    """
    normals = [foot_force_summary(constraints, forces, i, state, mu) for i in feet]
    ratio = max(
        ((ft / fn if fn > 1e-9 else (math.inf if ft > 1e-9 else 0.0)) for fn, ft in normals),
        default=0.0,
    )
    kinds = constraints.kinds
    points = [float(forces[j]) for j in constraints.normal_rows if kinds[j].axis == "z"]
    return [fn for fn, _ in normals], ratio, points
