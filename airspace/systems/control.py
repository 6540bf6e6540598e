"""DECIDE, ACT and INTEGRATE: course keeping, guidance dispatch, envelope, dynamics.

Guidance runs as one batched call per plugin instance: rows are sorted by slot, gathered into
read-only arrays, the plugin fills its pre-allocated outputs, and the outputs are checked and
scattered back. Python loops here run over plugin instances, never over agents.
"""

from __future__ import annotations

import numpy as np

from airspace.components import Agent, Control, Envelope, Kinematics, Route, TrackSlots
from airspace.config.schema import CourseKeeping
from airspace.ecs.schedule import Phase, system
from airspace.errors import PluginError, interruption
from airspace.guidance.protocol import GuidanceBatch, GuidanceOutput, Tracks
from airspace.kernels import dynamics, sensing
from airspace.systems.air import AirMass, fly
from airspace.systems.resources import EventLog
from airspace.systems.slots import GuidanceSlots


@system(
    Phase.DECIDE,
    reads={"kinematics.*", "route.*", "envelope.*", CourseKeeping},
    writes={"control.acc_ck", "control.psi_ref", "control.v_ref"},
)
def course_keeping(world) -> None:
    """Eq. 13 toward the current waypoint, for every agent."""
    ck = world.resources[CourseKeeping]
    f = world.fleet
    k, r, e, c = f.view(Kinematics), f.view(Route), f.view(Envelope), f.view(Control)
    dynamics.course_keeping(
        k.pos,
        k.vel,
        k.heading,
        r.wp,
        r.idx,
        r.n,
        e.accel_max,
        e.climb_max,
        e.descent_max,
        ck.k_v_per_s,
        ck.k_psi_per_s,
        ck.k_z_per_s,
        ck.k_vz_per_s,
        ck.decel_fraction,
        ck.arrive_radius_m,
        c.acc_ck,
        c.psi_ref,
        c.v_ref,
        k.wind,
    )


@system(
    Phase.DECIDE,
    after=("course_keeping",),
    reads={
        "kinematics.*",
        "route.*",
        "envelope.*",
        "control.acc_ck",
        "control.psi_ref",
        "control.v_ref",
        "agent.*",
        "trk.*",
        GuidanceSlots,
    },
    writes={
        "control.acc_cmd",
        "agent.mode",
        "agent.intent",
        "agent.t_avoid",
        "agent.overriding",
        EventLog,
        "plugin*",  # the plugins' state columns, plugin<slot>.<field>
    },
)
def run_guidance(world) -> None:
    """Gather each plugin's rows, call it once, check and scatter its outputs."""
    slots = world.resources[GuidanceSlots]
    f = world.fleet
    a, c = f.view(Agent), f.view(Control)
    step = world.clock.step
    mode_before = a.mode.copy()
    # Rows whose plugin left them in course keeping follow fresh course keeping every step,
    # also between their plugin's decisions (held outputs apply to the other modes only).
    follow = slots.mode_is_course[a.mode]
    c.acc_cmd[follow] = c.acc_ck[follow]
    if f.n and len(slots.plugins) == 1:  # one plugin: its rows need no sorting
        inst = slots.plugins[0]
        if step % inst.stride == 0:
            mine = a.slot == 0
            if _passive(inst):
                _course_only(world, inst, mine if not mine.all() else slice(None))
            else:
                _decide(world, slots, inst, np.flatnonzero(mine))
    elif f.n:
        order = np.argsort(a.slot, kind="stable")
        bounds = np.searchsorted(a.slot[order], np.arange(len(slots.plugins) + 1))
        for slot, inst in enumerate(slots.plugins):
            if step % inst.stride:
                continue
            rows = order[bounds[slot] : bounds[slot + 1]]
            if _passive(inst):
                _course_only(world, inst, rows)
            else:
                _decide(world, slots, inst, rows)
    changed = a.mode != mode_before
    if changed.any():
        rows = np.flatnonzero(changed)
        world.resources[EventLog].add(
            world.clock.t_s,
            "mode_change",
            f.eid[rows],
            pos=f.column("kinematics.pos")[rows],
            mode=a.mode[rows] + 1,  # events.modes[0] is the empty mode
        )
    # avoiding: a plugin holds a mode of kind "resolution" with a command of its own (a traffic
    # advisory or information gathering does not count; see protocol.MODE_KINDS)
    if a.overriding.any():
        a.t_avoid[a.overriding & (slots.mode_kind[a.slot, a.mode] == 2)] += world.clock.dt_s


def _passive(inst) -> bool:
    """Whether the instance is the core's ``none`` with its own decide() (not one replaced on
    the instance, e.g. wrapped to watch its batches): its batch need not be gathered."""
    return inst.passive and "decide" not in vars(inst.plugin)


def _course_only(world, inst, rows) -> None:
    """What :func:`_decide` does for a plugin whose decide() leaves its batch as it is (the
    core's ``none``): course keeping's command, mode 0, no intent, not overriding; no batch
    is gathered. ``rows``: an index array, a boolean mask or a slice of the fleet table."""
    f = world.fleet
    a, c = f.view(Agent), f.view(Control)
    c.acc_cmd[rows] = c.acc_ck[rows]
    a.overriding[rows] = False
    a.mode[rows] = inst.mode_ids[0]
    a.intent[rows] = 0


def _decide(world, slots, inst, rows: np.ndarray) -> None:
    f = world.fleet
    k, r, e, c, a = (f.view(x) for x in (Kinematics, Route, Envelope, Control, Agent))
    m = rows.size
    state = {name: f.column(key)[rows] for name, key in inst.state_keys.items()}
    target = r.wp[rows, r.idx[rows].astype(np.int64), :3]
    batch = GuidanceBatch(
        t_s=world.clock.t_s,
        dt_s=inst.stride * world.clock.dt_s,
        eid=_ro(f.eid[rows]),
        pos=_ro(k.pos[rows]),
        vel=_ro(k.vel[rows]),
        heading_rad=_ro(k.heading[rows]),
        target=_ro(target),
        psi_ref_rad=_ro(c.psi_ref[rows]),
        v_ref_mps=_ro(c.v_ref[rows]),
        acc_ck=_ro(c.acc_ck[rows]),
        accel_max=_ro(e.accel_max[rows]),
        v_min=_ro(e.v_min[rows]),
        v_max=_ro(e.v_max[rows]),
        climb_max=_ro(e.climb_max[rows]),
        descent_max=_ro(e.descent_max[rows]),
        turn_rate_max=_ro(e.turn_rate_max[rows]),
        floor_m=_ro(a.floor[rows]),
        priority=_ro(a.priority[rows]),
        cooperative=_ro(a.cooperative[rows]),
        tracks=gather_tracks(world, slots, rows if inst.uses_tracks else rows[:0], m),
        state=state,
    )
    out = GuidanceOutput(
        acc_cmd=c.acc_ck[rows].copy(),
        mode=np.zeros(m, np.int8),
        intent=np.zeros(m, np.int16),
    )
    try:
        inst.plugin.decide(batch, out)
    except PluginError:
        raise
    except Exception as exc:  # a plugin's bug is reported with its name and the sim time
        if (stop := interruption(exc)) is not None:  # a signal inside a compiled call
            raise stop from None
        raise PluginError(
            inst.name, f"decide() raised at t={world.clock.t_s:.2f} s: {exc!r}"
        ) from exc
    if not np.isfinite(out.acc_cmd).all():
        ok = np.isfinite(out.acc_cmd).all(axis=1)
        bad = batch.eid[~ok][:5]
        raise PluginError(inst.name, f"non-finite acc_cmd at t={world.clock.t_s:.2f} s, eids {bad}")
    if m and (out.mode.min() < 0 or out.mode.max() >= len(inst.modes)):
        raise PluginError(inst.name, f"mode outside 0..{len(inst.modes) - 1}")
    c.acc_cmd[rows] = out.acc_cmd
    moved = np.abs(out.acc_cmd - batch.acc_ck) > 1e-9
    a.overriding[rows] = moved[:, 0] | moved[:, 1] | moved[:, 2]  # (faster than along axis 1)
    a.mode[rows] = inst.mode_ids[out.mode]
    a.intent[rows] = out.intent
    for name, key in inst.state_keys.items():  # state was gathered (a copy): scatter it back
        f.column(key)[rows] = state[name]


def gather_tracks(world, slots, rows: np.ndarray, m: int | None = None) -> Tracks:
    """The tracks held by ``rows``, as CSR in batch-row order (slots in entity-index order).

    ``m`` is the batch size (``len(rows)`` by default); pass ``rows[:0]`` with the batch size
    for a plugin that declares ``uses_tracks = False``: it gets empty tracks, at no cost.
    """
    m = rows.size if m is None else m
    tk = world.fleet.view(TrackSlots)
    ptr, owner, *cols = sensing.gather_tracks(
        world.clock.t_s, np.ascontiguousarray(rows, np.int64), tk.other, tk.pos, tk.vel,
        tk.t_obs, tk.source, tk.coop, tk.prio, tk.intent, tk.conflict, tk.t_in, tk.t_cpa,
        tk.d_cpa_h,
    )  # fmt: skip
    if ptr.size < m + 1:  # (a plugin without tracks: its batch rows all hold none)
        ptr = np.zeros(m + 1, np.int64)
    eid, pos, vel, age, source, coop, prio, intent, conflict, t_in, t_cpa, d_cpa = (
        _ro(x) for x in cols
    )
    return Tracks(ptr=ptr, owner=owner, eid=eid, pos=pos, vel=vel, age_s=age, source=source,
                  cooperative=coop, priority=prio, intent=intent, conflict=conflict,
                  t_in_s=t_in, t_cpa_s=t_cpa, d_cpa_h_m=d_cpa)  # fmt: skip


def _ro(x: np.ndarray) -> np.ndarray:
    x = np.ascontiguousarray(x)
    x.flags.writeable = False  # a gathered copy: writing to it would silently do nothing
    return x


@system(
    Phase.ACT,
    reads={"control.acc_cmd", "kinematics.vel", "kinematics.wind", "envelope.*"},
    writes={"control.acc"},
)
def apply_envelope(world) -> None:
    """Clip every command into its aircraft's flight envelope (limits on the air velocity)."""
    f = world.fleet
    k, e, c = f.view(Kinematics), f.view(Envelope), f.view(Control)
    dynamics.apply_envelope(
        c.acc_cmd,
        k.vel - k.wind,  # through the air (exactly vel in still air)
        e.accel_max,
        e.accel_box,
        e.v_min,
        e.v_max,
        e.vz_accel_max,
        e.turn_rate_max,
        world.clock.dt_s,
        c.acc,
    )


@system(
    Phase.INTEGRATE,
    reads={"control.acc", "envelope.*", AirMass},
    writes={"kinematics.*", "agent.flown"},
)
def integrate_kinematics(world) -> None:
    """Advance every agent by one step under its held, clipped acceleration, through the air."""
    f = world.fleet
    k, e, c, a = f.view(Kinematics), f.view(Envelope), f.view(Control), f.view(Agent)
    fly(
        world.resources[AirMass],
        world.clock.t_s,
        k.pos,
        k.vel,
        k.heading,
        k.wind,
        c.acc,
        world.clock.dt_s,
        e.v_max,
        e.climb_max,
        e.descent_max,
        a.flown,
    )
