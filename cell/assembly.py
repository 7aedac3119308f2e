"""The runtime of the assembly: switches press fits, threads and tethers on when the physics says so.

The scene (cell/scene.py) holds, per product, the attachments the product file declares: inactive
weld equalities (press fits, thread engagements) and slack tether tendons (`scene_attachments`).
`Assembly.update(data)`, called by the cell after every control period, looks at the contact forces
(in every physics step of the period, from the pair sensors that `add_attachment_sensors` puts on the
model) and the poses and:

- a press fit snaps (its weld switches on, holding the pose of that instant) when the normal contact
  force between child and parent exceeds the fit's force and the child's origin is on the axis of
  the parent's site, not tilted from it;
- a thread engages (the piece is welded to the parent's thread carrier, whose hinge and slide are
  coupled by the pitch) when the piece sits coaxially at the thread's start and is turned in the
  screwing sense; turning it further drives the slide to the end of its travel;
- a tether fixes (its tendon's upper range becomes its length plus its slack) when its two pieces
  are pressed together with more than its force.

Attachments are never undone: an assembled product stays assembled.
"""

from dataclasses import dataclass

import mujoco
import numpy as np

from cell.scene import Attachments

# Alignment for a thread: the child's axis within 3 mm of the thread's, tilted under 5°.
COAXIAL_TOLERANCE_M = 3e-3
TILT_TOLERANCE_RAD = np.radians(5.0)
# A thread catches when the piece's mating face is this close to the thread's start (along the
# axis) and it turns faster than this in the screwing sense.
THREAD_START_TOLERANCE_M = 1.5e-3
THREAD_CATCH_SPEED_RAD_S = 0.5
# A thread is home within 10 % of its travel of the end (0.3-0.5 mm): the last fraction of a
# millimetre is taken by the stiff contact of the screwed piece on its seat face.
THREAD_HOME = 0.9
# Threads are only looked at when the piece is this near the carrier.
THREAD_NEAR_M = 0.05
# Contacts of one pair a pair sensor reports one by one (the shaker's pairs meet in at most 8: box
# and cylinder collisions give up to 4 points per geom pair); a `found` above it raises.
PAIR_CONTACTS = 16
_FOUND_FORCE = 3  # the contact sensor's fields `found` and `force` (mjtConDataField bits 0 and 1)


def history_index(model: mujoco.MjModel, sensor: int) -> np.ndarray:
    """Where in data.history a sensor's samples are: (nsample, dim) indices, in the ring buffer's
    order (a sensor's buffer holds 2 header numbers, the samples' times, then their values), for one
    gather of several sensors at once."""
    samples, dim = int(model.sensor_history[sensor, 0]), int(model.sensor_dim[sensor])
    start = int(model.sensor_historyadr[sensor]) + 2 + samples
    return np.arange(start, start + samples * dim).reshape(samples, dim)


def _pair_sensor(child: str, parent: str) -> str:
    return f"attach_{child}_{parent}"


def _pairs(attachments: Attachments) -> list[tuple[str, str]]:
    """The (child, parent) body names whose contact force an attachment watches, each once."""
    pairs = [(f.child, f.parent) for f in attachments.fits] + [(t.source, t.target) for t in attachments.tethers]
    return list(dict.fromkeys(pairs))


def _thread_sensor(child: str, carrier: str) -> str:
    return f"near_{child}_{carrier}"


def add_attachment_sensors(spec: mujoco.MjSpec, attachments: Attachments, substeps: int) -> None:
    """A contact sensor per watched pair with a history of `substeps` samples: each contact's normal
    force in every physics step of a control period, so that a force that passes a fit's threshold
    in any of them is seen (the sensor's contact frame keeps the normal first, as mj_contactForce);
    and per thread weld, where its piece is in the carrier's frame (its last sample), so that one
    gather of the history tells whether anything could switch on (`Assembly.switch_indices`)."""
    for child, parent in _pairs(attachments):
        spec.add_sensor(name=_pair_sensor(child, parent), type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_BODY, objname=child, reftype=mujoco.mjtObj.mjOBJ_BODY,
                        refname=parent, intprm=[_FOUND_FORCE, 0, PAIR_CONTACTS], nsample=substeps)
    for weld in dict.fromkeys((w.child, w.carrier) for w in attachments.threads):
        spec.add_sensor(name=_thread_sensor(*weld), type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                        objtype=mujoco.mjtObj.mjOBJ_XBODY, objname=weld[0], reftype=mujoco.mjtObj.mjOBJ_XBODY,
                        refname=weld[1], nsample=1)


@dataclass(frozen=True)
class AssemblyState:
    """What the attachments are at one instant: the welds' and tethers' parameters the assembly
    writes into the model, and what it has switched on."""

    eq_data: np.ndarray
    eq_obj2id: np.ndarray
    tendon_range: np.ndarray
    events: tuple["Event", ...] = ()
    links: tuple[tuple[int, int], ...] = ()
    tethers: tuple[tuple[int, int], ...] = ()


@dataclass(frozen=True)
class Event:
    """One attachment switched on at simulated `time`: kind is snap, screw or tether."""

    time: float
    kind: str
    name: str


def _pose(data: mujoco.MjData, body: int) -> tuple[np.ndarray, np.ndarray]:
    return data.xpos[body].copy(), data.xmat[body].reshape(3, 3).copy()


def _aligned(child_pos: np.ndarray, child_rot: np.ndarray, axis_pos: np.ndarray, axis_rot: np.ndarray,
             child_point: np.ndarray, axis_sign: float, coaxial: float, tilt_limit: float,
             axial_tolerance: float | None) -> bool:
    """Is `child_point` (child frame) within `coaxial` of the z axis of a frame (an attachment's
    site or a thread's carrier) and the child's z within `tilt_limit` of sign * that axis? With
    axial_tolerance, also within that distance of the frame's origin along the axis."""
    local = axis_rot.T @ (child_pos + child_rot @ child_point - axis_pos)
    tilt = np.arccos(np.clip(axis_sign * child_rot[:, 2] @ axis_rot[:, 2], -1.0, 1.0))
    if np.hypot(local[0], local[1]) > coaxial or tilt > tilt_limit:
        return False
    return axial_tolerance is None or abs(local[2]) <= axial_tolerance


def _pair_of(a: int, b: int) -> tuple[int, int]:
    """Two bodies as a watched pair: the lower id first."""
    return (a, b) if a < b else (b, a)


def switch_shown(found: np.ndarray, positions: np.ndarray) -> bool:
    """What `Assembly.may_switch` reads at the history indices of `switch_indices`: whether any
    pair of `found` counts touches, or any of the pieces at `positions` (3 numbers each, in their
    threads' carrier frames) is within THREAD_NEAR_M of its thread's carrier."""
    positions = positions.reshape(-1, 3)
    return bool(found.any()) or bool((np.einsum("ij,ij->i", positions, positions) < THREAD_NEAR_M ** 2).any())


def relative_pose(data: mujoco.MjData, body1: int, body2: int) -> np.ndarray:
    """Pose of body2 in body1's frame (position, quaternion): a weld's relpose that holds them as they are."""
    pos1, rot1 = _pose(data, body1)
    inverse, relative = np.zeros(4), np.zeros(4)
    mujoco.mju_negQuat(inverse, data.xquat[body1])
    mujoco.mju_mulQuat(relative, inverse, data.xquat[body2])
    return np.concatenate([rot1.T @ (data.xpos[body2] - pos1), relative])


def weld_now(model: mujoco.MjModel, data: mujoco.MjData, eq: int, body2: int | None = None) -> None:
    """Switch weld `eq` on, holding its bodies in the pose they have now; `body2` first retargets
    the weld's second body (one weld then serves a hand and whatever piece it takes)."""
    if body2 is not None:
        model.eq_obj2id[eq] = body2
    mujoco.mj_kinematics(model, data)  # after mj_step, xpos lags qpos by one step
    model.eq_data[eq, 0:3] = 0.0  # anchor at body2's origin
    model.eq_data[eq, 3:10] = relative_pose(data, int(model.eq_obj1id[eq]), int(model.eq_obj2id[eq]))
    data.eq_active[eq] = 1


@dataclass(frozen=True)
class Thread:
    """One thread's carrier (a body of the threaded piece `parent`), its coupled hinge and slide, and
    the welds that engage a piece on it (by the piece's body); the pieces meet it with the point
    `mating_point` of their frame, their z along (`axis_sign` +1) or against the carrier's."""

    carrier: int
    parent: int
    mating_point: np.ndarray
    axis_sign: float
    turn_qpos: int
    advance_qpos: int
    travel: float
    turns: float  # the hinge's range (rad)
    welds: dict[int, int]  # child body -> weld equality

    @property
    def pitch(self) -> float:
        """Advance per turn (m)."""
        return self.travel * 2 * np.pi / self.turns


@dataclass(frozen=True)
class _Fit:
    eq: int
    child: int
    parent: int
    site: int
    force: float
    coaxial: float
    tilt: float


@dataclass(frozen=True)
class _Tether:
    tendon: int
    source: int
    target: int
    force: float
    slack: float


class Assembly:
    """Watches one model's attachments (those the scene built from the layout: `scene_attachments`).
    It writes the welds' relpose and the tethers' range into `model` when they switch on (and
    restores them on `reset`), so use one Assembly per model."""

    def __init__(self, model: mujoco.MjModel, attachments: Attachments) -> None:
        self.model = model
        self.events: list[Event] = []
        self._initial = AssemblyState(model.eq_data.copy(), model.eq_obj2id.copy(), model.tendon_range.copy())
        body, eq = (lambda name: model.body(name).id), (lambda name: model.equality(name).id)
        self._fits = [_Fit(eq(f.eq), body(f.child), body(f.parent), model.site(f.site).id, f.fit.force,
                           f.fit.position_m, f.fit.tilt_rad) for f in attachments.fits]
        self.threads: dict[str, Thread] = {}
        for weld in attachments.threads:
            if weld.carrier not in self.threads:
                carrier = body(weld.carrier)
                turn, advance = model.joint(f"{weld.carrier}_turn").id, model.joint(f"{weld.carrier}_advance").id
                self.threads[weld.carrier] = Thread(
                    carrier, int(model.body_parentid[carrier]), weld.mating_point, weld.axis_sign,
                    int(model.jnt_qposadr[turn]), int(model.jnt_qposadr[advance]),
                    float(model.jnt_range[advance, 1]), float(model.jnt_range[turn, 1]), {})
            self.threads[weld.carrier].welds[body(weld.child)] = eq(weld.eq)
        self._tether_specs = [_Tether(model.tendon(t.tendon).id, body(t.source), body(t.target), t.force, t.slack)
                              for t in attachments.tethers]
        # Body pairs whose contact force matters, for a fast filter of the contacts.
        pairs = [(f.child, f.parent) for f in self._fits] + [(t.source, t.target) for t in self._tether_specs]
        self._watched = np.zeros((model.nbody, model.nbody), dtype=bool)
        for a, b in pairs:
            self._watched[a, b] = self._watched[b, a] = True
        # Where the model has them (a CellSim's: several physics steps per update), the pair sensors'
        # histories; else the contacts of the one step before each update.
        sensed = [(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, _pair_sensor(a, b)), a, b)
                  for a, b in _pairs(attachments)]
        present = [(s, _pair_of(body(a), body(b))) for s, a, b in sensed if s >= 0]
        self._pair_sensors = [pair for _, pair in present]
        # Per pair sensor, per sample, PAIR_CONTACTS slots of (found, normal force, two tangential):
        # the history indices of each sample's `found` (every slot repeats it) and of the normals.
        index = (np.array([history_index(model, s).reshape(-1, PAIR_CONTACTS, 4) for s, _ in present])
                 if present else np.zeros((0, 1, PAIR_CONTACTS, 4), dtype=int))  # a product without fits
        self._pair_found, self._pair_normals = index[:, :, 0, 0], index[:, :, :, 1]
        # Rigid attachments (press fits, threads) and tethers, as (child, parent) pieces: a tethered
        # pair may be screwed together too.
        self._links: list[tuple[int, int]] = []
        self._tethers: list[tuple[int, int]] = []
        self._fits_by_pair: dict[tuple[int, int], list[_Fit]] = {}
        for fit in self._fits:
            self._fits_by_pair.setdefault(_pair_of(fit.child, fit.parent), []).append(fit)
        # Every (thread, child, weld), and their bodies as arrays for the per-step distance test.
        self._thread_welds = [(thread, child, weld) for thread in self.threads.values()
                              for child, weld in thread.welds.items()]
        self._thread_children = np.array([child for _, child, _ in self._thread_welds], dtype=int)
        self._thread_carriers = np.array([thread.carrier for thread, _, _ in self._thread_welds], dtype=int)
        self._thread_bodies = np.concatenate([self._thread_children, self._thread_carriers])  # one gather
        # Per thread weld, the history index of its piece's position in the carrier's frame, where the
        # model has the sensors.
        sensors = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR,
                                     _thread_sensor(model.body(child).name, model.body(thread.carrier).name))
                   for thread, child, _ in self._thread_welds]
        self._thread_positions = (np.array([history_index(model, k)[0] for k in sensors], dtype=int).reshape(-1, 3)
                                  if min(sensors, default=0) >= 0 else None)
        self._thread_eqs = np.array([weld for _, _, weld in self._thread_welds], dtype=int)
        # Per watched pair, the least force any of its attachments needs: less has nothing to switch on.
        self._tethers_by_pair: dict[tuple[int, int], list[_Tether]] = {}
        for tether in self._tether_specs:
            self._tethers_by_pair.setdefault(_pair_of(tether.source, tether.target), []).append(tether)
        self._least_force = {pair: min([f.force for f in self._fits_by_pair.get(pair, ())]
                                       + [t.force for t in self._tethers_by_pair.get(pair, ())])
                             for pair in {*self._fits_by_pair, *self._tethers_by_pair}}
        # The sensed pairs that still have an attachment to switch on, with their history indices:
        # found anew after each event and restore (a pair whose attachments are all on is not read,
        # though its pieces, assembled, touch at every tick).
        self._live_pairs: tuple[np.ndarray, np.ndarray, list[tuple[int, int]]] | None = None
        # With the threads not engaged, the history indices `may_switch` reads.
        self._switch_indices: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget every attachment (for a simulation reset to its keyframe)."""
        self.restore(self._initial)

    def save(self) -> AssemblyState:
        """The attachments now, to `restore` when the simulation goes back to this instant."""
        return AssemblyState(self.model.eq_data.copy(), self.model.eq_obj2id.copy(), self.model.tendon_range.copy(),
                             tuple(self.events), tuple(self._links), tuple(self._tethers))

    def restore(self, state: AssemblyState) -> None:
        self.model.eq_data[:], self.model.eq_obj2id[:] = state.eq_data, state.eq_obj2id
        self.model.tendon_range[:] = state.tendon_range
        self.events, self._links, self._tethers = list(state.events), list(state.links), list(state.tethers)
        self._live_pairs = self._switch_indices = None

    # -- queries ------------------------------------------------------------------------------
    def is_attached(self, child: int, parent: int) -> bool:
        """Is body `child` snapped onto, screwed on the thread of, or tethered to body `parent`?"""
        return (child, parent) in self._links or (child, parent) in self._tethers

    def group(self, body: int, tethered: bool = True) -> set[int]:
        """The body and every piece attached to it, directly or through others; without `tethered`,
        only the rigid attachments (press fits and threads), not the tethers."""
        links = self._links + self._tethers if tethered else self._links
        group, frontier = {body}, [body]
        while frontier:
            current = frontier.pop()
            for a, b in links:
                for here, there in ((a, b), (b, a)):
                    if here == current and there not in group:
                        group.add(there)
                        frontier.append(there)
        return group

    def thread_progress(self, carrier: str, data: mujoco.MjData) -> float:
        """How far a thread is screwed (0 at its start, 1 home), by its carrier body's name."""
        thread = self.threads[carrier]
        return float(data.qpos[thread.advance_qpos] / thread.travel)

    def is_home(self, carrier: str, data: mujoco.MjData) -> bool:
        return self.thread_progress(carrier, data) >= THREAD_HOME

    def is_engaged(self, carrier: str, data: mujoco.MjData) -> bool:
        return any(data.eq_active[weld] for weld in self.threads[carrier].welds.values())

    def thread_start_pose(self, carrier: str, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Where the screwed piece's origin and rotation must be for its mating face to sit where the
        thread catches, coaxial (its z along or against the carrier's, as the piece mates)."""
        thread = self.threads[carrier]
        # The piece catches where the carrier is now (it engages there, as `update` checks).
        start = data.xpos[thread.carrier]
        axes = data.xmat[thread.carrier].reshape(3, 3)
        rotation = axes if thread.axis_sign > 0 else axes @ np.diag([1.0, -1.0, -1.0])
        return start - rotation @ thread.mating_point, rotation

    # -- switching on -------------------------------------------------------------------------
    def attach(self, data: mujoco.MjData, child: int, parent: int) -> None:
        """Make an attachment as a person would (the human's sub-actions): the pair's press fit or tether."""
        for fit in self._fits:
            if (fit.child, fit.parent) == (child, parent):
                self.events.append(self._weld(data, fit.eq, child, parent, "snap"))
                return
        for tether in self._tether_specs:
            if (tether.source, tether.target) == (child, parent):
                self.events.append(self._tether(data, tether))
                return
        raise KeyError(f"no attachment of {self.model.body(child).name} to {self.model.body(parent).name}")

    def engage(self, data: mujoco.MjData, carrier: str, child: int) -> None:
        """Engage a thread as a person would: the piece is welded to the carrier where it is."""
        self.events.append(self._catch(data, self.threads[carrier], child))

    def update(self, data: mujoco.MjData) -> list[Event]:
        """Switch on whatever the current state warrants; returns the new events."""
        # Only the pairs pressed harder than the least force of any of their attachments: a pair that
        # stays in contact once assembled, its pieces resting on each other, is not looked at each tick.
        forces = {pair: force for pair, force in self._contact_forces(data).items() if force > self._least_force[pair]}
        new = []
        for pair in forces:  # usually none
            for fit in self._fits_by_pair.get(pair, ()):
                if (not data.eq_active[fit.eq] and forces[pair] > fit.force
                        and _aligned(data.xpos[fit.child], data.xmat[fit.child].reshape(3, 3),
                                     data.site_xpos[fit.site], data.site_xmat[fit.site].reshape(3, 3),
                                     np.zeros(3), 1.0, fit.coaxial, fit.tilt, None)):
                    new.append(self._weld(data, fit.eq, fit.child, fit.parent, "snap"))
        # The threads' tests, cheapest first and all at once: near, not engaged, turning in.
        if len(self._thread_welds):
            bodies = data.xpos[self._thread_bodies]
            offsets = bodies[:len(self._thread_welds)] - bodies[len(self._thread_welds):]
            near = np.einsum("ij,ij->i", offsets, offsets) < THREAD_NEAR_M ** 2
            if near.any():  # usually not: pieces are far from the threads they go on
                new.extend(self._catch_turning(data, np.flatnonzero(near & (data.eq_active[self._thread_eqs] == 0))))
        for tether in self._tether_specs if forces else ():
            if (tether.source, tether.target) not in self._tethers and \
                    forces.get(_pair_of(tether.source, tether.target), 0.0) > tether.force:
                new.append(self._tether(data, tether))
        self.events.extend(new)
        return new

    def _catch_turning(self, data: mujoco.MjData, near: np.ndarray) -> list[Event]:
        """Engage the threads of `near` (indices of thread welds) whose piece turns in, aligned."""
        if not len(near):
            return []
        # cvel's first three are the body's angular velocity in the world frame (what
        # mj_objectVelocity gives there, without its call); the carrier's z is its thread's axis.
        relative = data.cvel[self._thread_children[near], :3] - data.cvel[self._thread_carriers[near], :3]
        axes = data.xmat[self._thread_carriers[near]][:, 2::3]
        caught = []
        for index in near[np.einsum("ij,ij->i", relative, axes) > THREAD_CATCH_SPEED_RAD_S]:
            thread, child, weld = self._thread_welds[index]
            if _aligned(data.xpos[child], data.xmat[child].reshape(3, 3), data.xpos[thread.carrier],
                        data.xmat[thread.carrier].reshape(3, 3), thread.mating_point, thread.axis_sign,
                        COAXIAL_TOLERANCE_M, TILT_TOLERANCE_RAD, THREAD_START_TOLERANCE_M):
                caught.append(self._catch(data, thread, child))
        return caught

    def _contact_forces(self, data: mujoco.MjData) -> dict[tuple[int, int], float]:
        """Total normal contact force per watched pair of bodies in contact (lower id first): the
        largest of the physics steps since the last update where the pair sensors tell them."""
        if self._pair_sensors:
            return self._sensed_forces(data)
        forces: dict[tuple[int, int], float] = {}
        if not data.ncon:
            return forces
        bodies = self.model.geom_bodyid[data.contact.geom[:data.ncon]]
        watched = np.flatnonzero(self._watched[bodies[:, 0], bodies[:, 1]])  # symmetric: either order
        wrench = np.zeros(6)
        for index in watched:
            mujoco.mj_contactForce(self.model, data, int(index), wrench)
            pair = _pair_of(int(bodies[index, 0]), int(bodies[index, 1]))
            forces[pair] = forces.get(pair, 0.0) + wrench[0]
        return forces

    def may_switch(self, data: mujoco.MjData) -> bool:
        """Whether `update` could switch anything on in this state: a pair with an attachment still
        off in contact in a step of the period, or a piece near a thread it has not engaged (a
        model without the sensors of `add_attachment_sensors`: always True)."""
        if self._thread_positions is None or (self._fits or self._tether_specs) and not self._pair_sensors:
            return True
        found, threads = self.switch_indices(data)
        return switch_shown(data.history[found], data.history[threads])

    def switch_indices(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """History indices of what `may_switch` reads: the `found` counts of the pairs with an
        attachment still off, and the positions (3 a thread) of the pieces of the threads not
        engaged. The same arrays until an attachment switches on or the state is restored."""
        if self._switch_indices is None:
            found, _, _ = self._live(data)
            free = np.flatnonzero(data.eq_active[self._thread_eqs] == 0)
            self._switch_indices = (found.ravel(), self._thread_positions[free].ravel())
        return self._switch_indices

    def _live(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
        if self._live_pairs is None:
            live = [k for k, pair in enumerate(self._pair_sensors) if self._pending(data, pair)]
            self._live_pairs = (self._pair_found[live], self._pair_normals[live], [self._pair_sensors[k] for k in live])
        return self._live_pairs

    def _pending(self, data: mujoco.MjData, pair: tuple[int, int]) -> bool:
        """Whether an attachment of the pair is still off."""
        return (any(not data.eq_active[fit.eq] for fit in self._fits_by_pair.get(pair, ()))
                or any((t.source, t.target) not in self._tethers for t in self._tethers_by_pair.get(pair, ())))

    def _sensed_forces(self, data: mujoco.MjData) -> dict[tuple[int, int], float]:
        found_index, normals_index, pairs = self._live(data)
        found = data.history[found_index]  # (pairs, samples): one gather a tick
        if not found.any():  # most ticks: no watched pair touches
            return {}
        touching = np.flatnonzero(found.any(axis=1))
        if found.max() > PAIR_CONTACTS:
            worst = int(found.max(axis=1).argmax())
            raise RuntimeError(f"{found.max():.0f} contacts between bodies {pairs[worst]}, more "
                               f"than the {PAIR_CONTACTS} their sensor reports")
        largest = data.history[normals_index[touching]].sum(axis=2).max(axis=1)
        return {pairs[k]: float(f) for k, f in zip(touching, largest)}

    def _catch(self, data: mujoco.MjData, thread: Thread, child: int) -> Event:
        """Engage a thread: the piece held on the carrier with its mating point at the thread's
        start, on its axis. A thread draws what it catches onto itself (the catch allows
        THREAD_START_TOLERANCE_M along the axis and COAXIAL_TOLERANCE_M off it), so its end, where the
        piece meets its face, is the end of the travel whatever the catch."""
        weld = thread.welds[child]
        event = self._weld(data, weld, child, thread.carrier, "screw")
        self.model.eq_data[weld, 3:6] = thread.mating_point  # the carrier's origin in the child's frame
        return event

    def _weld(self, data: mujoco.MjData, eq: int, child: int, parent: int, kind: str) -> Event:
        """Switch weld `eq` on, holding child and parent in the pose they have now."""
        weld_now(self.model, data, eq)
        self._live_pairs = self._switch_indices = None
        # A thread's weld holds the piece to the carrier, a child body of the threaded piece.
        self._links.append((child, int(self.model.body_parentid[parent]) if kind == "screw" else parent))
        return Event(float(data.time), kind, self.model.equality(eq).name)

    def _tether(self, data: mujoco.MjData, tether: _Tether) -> Event:
        # The tether's end is now fixed on the source piece; a strap folds, so the piece may move away
        # from where it was pressed (the small cap onto the spout, for the shaker's Screw_C1).
        self.model.tendon_range[tether.tendon, 1] = float(data.ten_length[tether.tendon]) + tether.slack
        self._tethers.append((tether.source, tether.target))
        self._live_pairs = self._switch_indices = None
        return Event(float(data.time), "tether", self.model.tendon(tether.tendon).name)
