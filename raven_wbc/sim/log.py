"""The log of a simulation run: time series, contact events, and their file format.

A log saves to one ``.npz`` (``numpy.load(path)`` reads it in one line; :meth:`SimLog.load`
rebuilds the object) and optionally to CSV.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from raven_wbc.exceptions import SimulationError, UnknownNameError
from raven_wbc.io import atomic_path, write_text_atomic


@dataclass(frozen=True)
class Event:
    """A contact event.

    Attributes:
        time_s: time of the event (s), interpolated inside the integration step.
        kind: ``takeoff``, ``touchdown``, ``liftoff``, ``stop_engaged``, ``stop_released``,
            ``limit_engaged``, ``limit_released``, ``slip`` or ``phase``.
        foot: foot name (``leg`` planar, ``left``/``right`` in 3D), or ``""`` (take-off,
            joint limits).
        element: contact element concerned, the joint stop (``ankle.lower``) of a
            ``limit_`` event, or ``""``.
        rule: the rule that fired, in words (e.g. ``normal force crossed zero``).
        phase_before: the foot's phase before the event.
        phase_after: the foot's phase after.
    """

    time_s: float
    kind: str
    foot: str = ""
    element: str = ""
    rule: str = ""
    phase_before: str = ""
    phase_after: str = ""

    def as_dict(self) -> dict[str, Any]:
        """The event as a JSON-ready dict."""
        return dict(self.__dict__)


SERIES = (
    "t",
    "q",
    "v",
    "a",
    "tau_command",
    "tau_applied",
    "contact_forces",
    "limit_forces",
    "body_forces",
    "phase_codes",
    "kinetic_energy",
    "potential_energy",
    "spring_energy",
    "com",
    "com_velocity",
    "point_forces",
    "generalized_external",
    "push_world",
    "torque_lower",
    "torque_upper",
    "power_legs",
    "power_external",
)


@dataclass
class SimLog:
    """Time series of a run (one row per logged integration step) and its events.

    Attributes:
        t: time (s), shape (N,).
        q, v, a: configuration, velocity, acceleration (N, nq / nv).
        tau_command, tau_applied: actuated torques asked and delivered after saturation.
        contact_forces: per foot, ``3 P + 1`` slots (N, (3 P + 1) n_feet): the world x, y, z
            force of each of P points, then the stop's reaction (N m), with P = max(2, the
            most points of a foot). Feet of one or two points have the 7 slots (joint point
            x, y, z, tip x, y, z, stop); a point foot's one point is the tip. A sole's
            points are in their order (:class:`~raven_wbc.core.feet.SolePoint` k in triple
            k). Zero where an element is inactive or carries no row (a sole's points beyond
            its support triangle: the logged split is one of the many that carry its load).
            A sliding point's x, y hold its Coulomb friction, mu f_n along the friction
            direction. :meth:`foot_point_forces` and :meth:`stop_forces` read the layout.
        limit_forces: reaction of each joint stop (N, len(robot.joint_stops)), N m (N for a
            prismatic joint); zero while the joint is inside its limits.
        body_forces: ground force on each body contact (N, 3 n_body), world x, y, z; zero
            while it does not touch.
        phase_codes: per foot, the index of its phase in ``phase_names`` (N, n_feet).
            ``phase_names`` starts with the :class:`~raven_wbc.core.contact.Phase` names
            (their codes never change); a sole's other phases (``POINTS_0_1``...) follow in
            the order they first occur.
        kinetic_energy, potential_energy, spring_energy: (N,), J.
        com, com_velocity: centre of mass position and velocity (N, 3).
        point_forces: the external-force model's named point forces in the world frame
            (N, len(point_force_names), 3), N.
        generalized_external: the external-force model's generalized force (N, nv).
        push_world: total unknown external force of the pushes (N, 3), N.
        torque_lower, torque_upper: the envelope at each step (N, n_act).
        power_legs: power drawn by the actuated joints (N,), W.
        power_external: power drawn by the external-force model's actuators (N,), W.
        events: contact events step by step, and within a step in the order the simulator
            resolved them (e.g. a lift-off before the touchdown found at the step's end). An
            event carries the time it happened within its step (a touchdown: when its point
            crossed the ground), so within one step the times need not increase
            (:func:`~raven_wbc.experiments.summary.takeoff_instant` relies on the order: do
            not sort the list by time).
        meta: scenario/robot description (JSON-serializable).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau_command: np.ndarray
    tau_applied: np.ndarray
    contact_forces: np.ndarray
    limit_forces: np.ndarray
    body_forces: np.ndarray
    phase_codes: np.ndarray
    kinetic_energy: np.ndarray
    potential_energy: np.ndarray
    spring_energy: np.ndarray
    com: np.ndarray
    com_velocity: np.ndarray
    point_forces: np.ndarray
    generalized_external: np.ndarray
    push_world: np.ndarray
    torque_lower: np.ndarray
    torque_upper: np.ndarray
    power_legs: np.ndarray
    power_external: np.ndarray
    events: list[Event] = field(default_factory=list)
    phase_names: tuple[str, ...] = ()
    point_force_names: tuple[str, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def events_of(self, kind: str) -> list[Event]:
        """Events of one kind."""
        return [e for e in self.events if e.kind == kind]

    @property
    def total_energy(self) -> np.ndarray:
        """Kinetic + gravitational + spring energy (N,), J."""
        return self.kinetic_energy + self.potential_energy + self.spring_energy

    @property
    def power_in(self) -> np.ndarray:
        """Electrical power drawn (N,), W: the joints' and the force actuators'."""
        return self.power_legs + self.power_external

    @property
    def energy_in(self) -> np.ndarray:
        """Electrical energy drawn since the start (N,), J.

        Each row's power counts over the step that ends at it (the first row's is empty).
        """
        return np.cumsum(self.power_in * np.diff(self.t, prepend=self.t[0]))

    @property
    def n_feet(self) -> int:
        """Number of feet (columns of ``phase_codes``)."""
        return int(self.phase_codes.shape[1]) if self.phase_codes.ndim == 2 else 1

    @property
    def points_per_foot(self) -> int:
        """P, the point slots per foot of ``contact_forces`` (2 unless a foot has more points).

        Raises:
            SimulationError: ``contact_forces`` does not have ``(3 P + 1) n_feet`` columns.
        """
        width, feet = int(self.contact_forces.shape[1]), self.n_feet
        if feet == 0 or width % feet or (width // feet - 1) % 3 or width // feet < 7:
            raise SimulationError(
                f"contact_forces has {width} columns for {feet} feet: not (3 P + 1) per foot"
            )
        return (width // feet - 1) // 3

    def foot_point_forces(self) -> np.ndarray:
        """Each point's world force (N, n_feet, P, 3), N: the layout of ``contact_forces``."""
        points = self.points_per_foot
        forces = self.contact_forces.reshape(len(self), self.n_feet, 3 * points + 1)
        return forces[:, :, : 3 * points].reshape(len(self), self.n_feet, points, 3)

    def stop_forces(self) -> np.ndarray:
        """Each foot's stop reaction (N, n_feet), N m."""
        points = self.points_per_foot
        return self.contact_forces.reshape(len(self), self.n_feet, 3 * points + 1)[:, :, -1]

    def time_to_rest(self, since: float, rest_speed: float, hold: float = 0.0) -> float | None:
        """Time (s) from ``since`` until the CoM's speed stays below ``rest_speed`` (m/s).

        Counted to the first logged instant after which every step to the end of the run is
        below it (0 if all are, from ``since`` on). None if the last step still moves, or
        if the rest lasts less than ``hold`` (s) before the run ends.
        """
        speeds = np.linalg.norm(self.com_velocity, axis=1)
        moving = np.nonzero((self.t >= since) & (speeds >= rest_speed))[0]
        if not moving.size:
            settled = since
        elif moving[-1] < len(self.t) - 1:
            settled = float(self.t[moving[-1] + 1])
        else:
            return None
        if float(self.t[-1]) - settled < hold:
            return None
        return max(0.0, settled - since)

    def foot_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """Per step and foot: total normal force and tangential magnitude (N), (N, n_feet) each.

        A foot's forces are summed over its points (world axes).
        """
        points = self.foot_point_forces()
        total = points[:, :, 0]
        for k in range(1, points.shape[2]):
            total = total + points[:, :, k]
        return total[:, :, 2], np.hypot(total[:, :, 0], total[:, :, 1])

    def point_force(self, name: str) -> np.ndarray:
        """The world force (N, 3) of one named point force (e.g. a thruster's), N.

        Raises:
            UnknownNameError: the force model logged no point force of that name.
        """
        if name not in self.point_force_names:
            raise UnknownNameError("point force", name, self.point_force_names)
        return self.point_forces[:, self.point_force_names.index(name)]

    def phases(self, foot: int = 0) -> list[str]:
        """Phase name of one foot at each logged step."""
        return [self.phase_names[c] for c in self.phase_codes[:, foot]]

    # ------------------------------------------------------------------ files
    def thinned(self, every: int) -> SimLog:
        """Every ``every``-th row (and the last), events and meta unchanged."""
        if every <= 1 or len(self) <= 1:
            return self
        rows = np.unique(np.r_[np.arange(0, len(self), every), len(self) - 1])
        arrays = {name: getattr(self, name)[rows] for name in SERIES}
        return SimLog(
            **arrays,
            events=list(self.events),
            phase_names=self.phase_names,
            point_force_names=self.point_force_names,
            meta=dict(self.meta),
        )

    def save(self, path: str | Path) -> Path:
        """Save to ``path`` (.npz) atomically, one row in ``meta["log_every"]`` (default 1).

        The in-memory log (what the summaries are computed from) has every integration step;
        ``[sim] log_every`` thins only the file.
        """
        path = Path(path)
        every = int(self.meta.get("log_every", 1))
        source = self.thinned(every)
        arrays = {name: getattr(source, name) for name in SERIES}
        arrays["events_json"] = np.array(json.dumps([e.as_dict() for e in self.events]))
        # The file holds the thinned rows: loaded and saved again it must not thin twice.
        meta = self.meta if every <= 1 else {**self.meta, "log_every": 1, "saved_every": every}
        arrays["meta_json"] = np.array(json.dumps(meta))
        arrays["phase_names"] = np.array(self.phase_names)
        arrays["point_force_names"] = np.array(self.point_force_names, dtype=str)
        with atomic_path(path) as tmp, open(tmp, "wb") as stream:
            np.savez_compressed(stream, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimLog:
        """Read a log written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise SimulationError(f"log file not found: {path}")
        required = (*SERIES, "events_json", "meta_json", "phase_names", "point_force_names")
        try:
            with np.load(path, allow_pickle=False) as data:
                missing = [n for n in required if n not in data]
                if missing:
                    raise SimulationError(f"{path} is not a raven_wbc log: missing {missing}")
                kwargs = {name: data[name] for name in SERIES}
                events = [Event(**e) for e in json.loads(str(data["events_json"]))]
                meta = json.loads(str(data["meta_json"]))
                names = tuple(str(s) for s in data["phase_names"])
                points = tuple(str(s) for s in data["point_force_names"])
        except (OSError, ValueError, EOFError, KeyError, TypeError, zipfile.BadZipFile) as exc:
            raise SimulationError(f"{path} is not a readable raven_wbc log ({exc})") from exc
        return cls(**kwargs, events=events, phase_names=names, point_force_names=points, meta=meta)

    def to_csv(self, path: str | Path) -> Path:
        """Write the main series as CSV (one row per step) atomically."""
        columns: list[str] = ["t"]
        blocks: list[np.ndarray] = [self.t[:, None]]
        for name in (
            "q",
            "v",
            "a",
            "tau_command",
            "tau_applied",
            "contact_forces",
            "com",
            "com_velocity",
        ):
            arr = getattr(self, name)
            columns += [f"{name}_{i}" for i in range(arr.shape[1])]
            blocks.append(arr)
        for name in ("kinetic_energy", "potential_energy", "spring_energy", "power_external"):
            columns.append(name)
            blocks.append(getattr(self, name)[:, None])
        for k, name in enumerate(self.point_force_names):
            columns += [f"{name}_world_{axis}" for axis in "xyz"]
            blocks.append(self.point_forces[:, k])
        table = np.hstack(blocks)
        lines = [",".join(columns)]
        lines += [",".join(f"{x:.10g}" for x in row) for row in table]
        return write_text_atomic(path, "\n".join(lines) + "\n")
