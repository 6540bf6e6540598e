"""BlueSky scenario files (``.scn``) in and out.

Reading (:func:`read_scn`, :func:`to_scenario`): every line is ``HH:MM:SS.hh>CMD args``, several
commands per line separated by ``;``; ``#`` starts a comment; a trailing ``\\`` continues the line;
arguments are separated by commas or spaces (an empty field between two commas is a missing
argument); commands and aircraft ids are case-insensitive; ``ACID CMD args`` means
``CMD ACID args``. Units follow BlueSky: altitudes in ft or ``FL``; speeds in kt CAS (``M0.8``
or a number between 0.1 and 1 is a Mach number), converted to true airspeed with the ISA;
vertical speeds in ft/min; headings in degrees true.

Understood: ``CRE``, ``DEL``, ``DEST``, ``ORIG``, ``ADDWPT``, ``DEFWPT``, ``ALT``, ``SPD``,
``HDG``, ``VS``, ``DT``, ``HOLD``, ``PCALL``, ``ASAS``/``CDMETHOD``, ``RESO``, ``ZONER``,
``ZONEDH``, ``DTLOOK``, ``SEED``, and the no-ops of a batch run (``OP``, ``FF``, ``LNAV``,
``VNAV``, ``PAN``, ``ZOOM``, ...). Everything else is reported once per occurrence with its
``file:line:col``, never dropped silently.

The timed commands become waypoint constraints of each flight's explicit route (the schema's
``flights`` routes): the importer predicts where the aircraft is at the command's time (flying
its route at the commanded speeds, turns and climbs taken as instantaneous) and inserts a
waypoint there; ``ALT`` changes the altitude of the waypoints after it (with ``VS``, as a ramp of
intermediate waypoints at that vertical speed), ``SPD`` their speed, ``HDG`` replaces the rest of
the route with a straight leg on the new heading, ``DEL`` ends the flight. An aircraft with no
destination keeps flying its last heading until the run ends (as in BlueSky).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from airspace.errors import ConfigError
from airspace.units import FPM, FT, KT, NM

# ------------------------------------------------------------------ units and the ISA

_T0, _P0, _RHO0, _A0 = 288.15, 101325.0, 1.225, 340.294
_R, _GAMMA, _LAPSE, _H_TROP = 287.05287, 1.4, -0.0065, 11000.0


def isa(h_m: np.ndarray | float):
    """ISA temperature [K], pressure [Pa], density [kg/m^3] at geopotential height ``h_m``."""
    h = np.asarray(h_m, float)
    ht = np.minimum(h, _H_TROP)
    temp = _T0 + _LAPSE * ht
    p = _P0 * (temp / _T0) ** (-9.80665 / (_LAPSE * _R))
    above = np.maximum(h - _H_TROP, 0.0)
    p = p * np.exp(-9.80665 * above / (_R * temp))
    return temp, p, p / (_R * temp)


def cas_to_tas(cas: float | np.ndarray, h_m: float | np.ndarray) -> np.ndarray:
    """Calibrated to true airspeed [m/s] (compressible, ISA)."""
    _, p, rho = isa(h_m)
    qdyn = _P0 * ((1 + _RHO0 * np.asarray(cas, float) ** 2 / (7 * _P0)) ** 3.5 - 1)
    return np.sqrt(7 * p / rho * ((1 + qdyn / p) ** (1 / 3.5) - 1))


def tas_to_cas(tas: float | np.ndarray, h_m: float | np.ndarray) -> np.ndarray:
    """True to calibrated airspeed [m/s] (compressible, ISA)."""
    _, p, rho = isa(h_m)
    qdyn = p * ((1 + rho * np.asarray(tas, float) ** 2 / (7 * p)) ** 3.5 - 1)
    return np.sqrt(7 * _P0 / _RHO0 * ((1 + qdyn / _P0) ** (1 / 3.5) - 1))


def mach_to_tas(mach: float, h_m: float) -> float:
    temp, _, _ = isa(h_m)
    return float(mach * np.sqrt(_GAMMA * _R * temp))


class ArgError(ValueError):
    """An argument that does not parse."""


def parse_alt(s: str) -> float:
    """``FL100`` or feet -> metres."""
    u = s.upper()
    try:
        if u.startswith("FL"):
            return float(u[2:]) * 100 * FT
        return float(u) * FT
    except ValueError:
        raise ArgError(f"altitude {s!r} is not FLnnn or feet") from None


def parse_spd(s: str, h_m: float, mach_below: float = 1.0) -> float:
    """kt CAS or Mach (``M0.8``, or 0.1 <= value < ``mach_below``) -> true airspeed [m/s].

    ``mach_below`` is 0 after ``CASMACHTHR 0`` (every plain number is then knots).
    """
    u = s.upper()
    try:
        if u.startswith("M"):
            return mach_to_tas(float(u[1:]), h_m)
        v = float(u)
    except ValueError:
        raise ArgError(f"speed {s!r} is not kt or a Mach number") from None
    if 0.1 <= v < mach_below:
        return mach_to_tas(v, h_m)
    if v < 0:
        raise ArgError(f"speed {s!r} is negative")
    return float(cas_to_tas(v * KT, h_m))


def parse_coord(s: str, neg: str) -> float:
    """Decimal degrees, or ``N52'30'15.5`` style degrees'minutes'seconds."""
    u = s.upper().strip()
    sign = 1.0
    if u and u[0] in "NSEW":
        sign = -1.0 if u[0] == neg else 1.0
        u = u[1:]
    try:
        if "'" in u or '"' in u:
            parts = [float(p) for p in re.split(r"['\"]", u) if p]
            deg = abs(parts[0]) + sum(p / 60**i for i, p in enumerate(parts[1:], 1))
            return sign * math.copysign(deg, parts[0] if parts[0] else 1.0)
        return sign * float(u)
    except (ValueError, IndexError):
        raise ArgError(f"coordinate {s!r} is not decimal degrees or N52'30'00.0") from None


def parse_hdg(s: str) -> float:
    u = s.upper()
    try:
        return float(u[:-1] if u.endswith(("M", "T")) else u) % 360.0
    except ValueError:
        raise ArgError(f"heading {s!r} is not degrees") from None


def parse_time(s: str) -> float:
    """``[[HH:]MM:]SS.hh`` -> seconds."""
    parts = s.strip().split(":")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ArgError(f"time {s!r} is not HH:MM:SS.hh") from None
    t = 0.0
    for v in vals:
        t = 60 * t + v
    return t


# ------------------------------------------------------------------ the file format


@dataclass
class Command:
    t_s: float
    name: str
    args: list[str]
    where: str  # file:line:col
    order: int = 0


_TS = re.compile(r"^\s*(\d+(?::\d+){0,2}(?:\.\d*)?)\s*>(.*)$")
_SEP = re.compile(r"\s*,\s*|\s+")

NOOPS = {"OP", "FF", "LNAV", "VNAV", "PAN", "ZOOM", "SWRAD", "ECHO", "TRAIL", "SCEN", "PLUGINS",
         "PLUGIN", "SYMBOL", "FILTERALT", "LABEL", "MCRE", "POS", "NOISE", "SAVEIC",
         "CRELOG", "COLOR", "RTF", "IMPLEMENTATION", "IMPL", "PRIORULES", "RMETHH", "RMETHV",
         "RESOOFF", "NORESO", "MAP", "SSD", "DUMPRTE", "LISTRTE", "SHOWTRAIL", "TIME", "DATE",
         "SETDATE", "RESET", "STOP", "QUIT", "EXIT", "CD", "DOC", "HELP", "PAUSE"}  # fmt: skip
KNOWN = {"CRE", "DEL", "DEST", "ORIG", "ADDWPT", "DEFWPT", "ALT", "SPD", "HDG", "VS", "DT",
         "HOLD", "PCALL", "ASAS", "CDMETHOD", "RESO", "ZONER", "ZONEDH", "DTLOOK", "SEED",
         "CRECONFS", "IC", "CASMACHTHR"} | NOOPS  # fmt: skip
# no effect on a batch run: they steer the display, logs, or the realtime pace
QUIET = NOOPS - {"MCRE", "CRELOG", "SAVEIC", "NOISE", "PRIORULES", "RMETHH",
                 "RMETHV", "IMPLEMENTATION", "IMPL"}  # fmt: skip


def _split_args(text: str) -> list[str]:
    text = text.strip()
    if not text:
        return []
    out: list[str] = []
    for t in text.split(","):
        parts = t.split()
        out.extend(parts if parts else [""])  # an empty field between two commas
    return out


def read_scn(path: Path, report: list[str], *, t_offset: float = 0.0, args: tuple = (),
             depth: int = 0, counter: list[int] | None = None) -> list[Command]:  # fmt: skip
    """All commands of ``path`` (``PCALL`` files included), sorted by time (stable)."""
    path = Path(path)
    counter = counter if counter is not None else [0]
    try:
        raw = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        raise ConfigError(f"{path}:1:1: cannot read the scenario file ({exc.strerror})") from None
    cmds: list[Command] = []
    lines: list[tuple[int, str]] = []
    buf, start = "", 0
    for no, line in enumerate(raw, 1):
        line = line.split("#", 1)[0].rstrip()
        if not buf:
            start = no
        if line.endswith("\\"):
            buf += line[:-1] + " "
            continue
        buf += line
        if buf.strip():
            lines.append((start, buf))
        buf = ""
    if buf.strip():
        lines.append((start, buf))
    for no, line in lines:
        for i, a in enumerate(args):
            line = line.replace(f"%{i}", str(a))
        m = _TS.match(line)
        if not m:
            report.append(f"{path}:{no}:1: line: no HH:MM:SS.hh> time stamp; ignored")
            continue
        t = parse_time(m[1]) + t_offset
        col = m.start(2) + 1
        for part in m[2].split(";"):
            text = part.strip()
            if not text:
                col += len(part) + 1
                continue
            col_here = col + len(part) - len(part.lstrip())
            toks = _split_args(text)
            name, rest = toks[0].upper(), toks[1:]
            where = f"{path}:{no}:{col_here}"
            if name == "PCALL":
                if not rest:
                    report.append(f"{where}: PCALL: no file given; ignored")
                else:
                    sub = Path(rest[0])
                    if not sub.suffix:
                        sub = sub.with_suffix(".scn")
                    if not sub.is_absolute():
                        sub = path.parent / sub
                    extra = rest[1:]
                    absolute = bool(extra) and extra[0].upper() == "ABS"
                    if extra and extra[0].upper() in ("ABS", "REL"):
                        extra = extra[1:]
                    if depth > 20:
                        raise ConfigError(f"{where}: PCALL: nested more than 20 deep (a loop?)")
                    if not sub.exists():
                        raise ConfigError(f"{where}: PCALL: {sub}: no such file")
                    cmds.extend(read_scn(sub, report, t_offset=0.0 if absolute else t,
                                         args=tuple(extra), depth=depth + 1,
                                         counter=counter))  # fmt: skip
            else:
                counter[0] += 1
                cmds.append(Command(t, name, rest, where, counter[0]))
            col += len(part) + 1
    cmds.sort(key=lambda c: (c.t_s, c.order))
    return cmds


# ------------------------------------------------------------------ aircraft types

#: BlueSky / ICAO type designators -> envelope (SI). Helicopters and drones; anything else is
#: fixed-wing and gets a generic envelope from its created speed.
TYPES: dict[str, dict] = {
    "EC35": {"v_max_mps": 72.0, "climb_max_mps": 7.6, "descent_max_mps": 7.6,
             "accel_max_mps2": 2.5, "turn_rate_max_dps": 20.0, "radius_m": 5.1},
    "H145": {"v_max_mps": 69.0, "climb_max_mps": 8.0, "descent_max_mps": 8.0,
             "accel_max_mps2": 2.5, "turn_rate_max_dps": 20.0, "radius_m": 5.5},
    "AS50": {"v_max_mps": 80.0, "climb_max_mps": 8.5, "descent_max_mps": 8.5,
             "accel_max_mps2": 2.5, "turn_rate_max_dps": 20.0, "radius_m": 5.4},
    "R44": {"v_max_mps": 67.0, "climb_max_mps": 5.0, "descent_max_mps": 5.0,
            "accel_max_mps2": 2.5, "turn_rate_max_dps": 20.0, "radius_m": 5.0},
    "AW39": {"v_max_mps": 80.0, "climb_max_mps": 10.0, "descent_max_mps": 10.0,
             "accel_max_mps2": 2.5, "turn_rate_max_dps": 20.0, "radius_m": 5.4},
    "MP20": {"v_max_mps": 15.0, "climb_max_mps": 5.0, "descent_max_mps": 5.0,
             "accel_max_mps2": 2.5, "turn_rate_max_dps": 90.0, "radius_m": 0.5},
    "MP30": {"v_max_mps": 15.0, "climb_max_mps": 5.0, "descent_max_mps": 5.0,
             "accel_max_mps2": 2.5, "turn_rate_max_dps": 90.0, "radius_m": 0.6},
    "M600": {"v_max_mps": 18.0, "climb_max_mps": 5.0, "descent_max_mps": 3.0,
             "accel_max_mps2": 3.0, "turn_rate_max_dps": 90.0, "radius_m": 0.6},
    "MAVIC": {"v_max_mps": 20.0, "climb_max_mps": 5.0, "descent_max_mps": 3.0,
              "accel_max_mps2": 4.0, "turn_rate_max_dps": 120.0, "radius_m": 0.2},
}  # fmt: skip
ALIASES = {"EC135": "EC35", "EC45": "H145", "BK17": "H145", "EC145": "H145", "AS350": "AS50",
           "H125": "AS50", "AW139": "AW39", "M100": "M600", "DRONE": "MAVIC", "UAV": "MAVIC",
           "AMZN": "MP20", "M200": "M600"}  # fmt: skip


def type_key(actype: str) -> str | None:
    """Table key of a BlueSky type, or None for fixed-wing."""
    u = actype.upper()
    u = ALIASES.get(u, u)
    return u if u in TYPES else None


def fixed_wing(v_mps: float) -> dict:
    """A generic fixed-wing envelope around the created speed (no hover)."""
    v = max(v_mps, 20.0)
    return {"v_min_mps": round(0.6 * v, 3), "v_max_mps": round(max(1.3 * v, v + 15.0), 3),
            "climb_max_mps": 12.7, "descent_max_mps": 15.0, "accel_max_mps2": 2.5,
            "turn_rate_max_dps": 3.0, "radius_m": 20.0}  # fmt: skip


# ------------------------------------------------------------------ building the scenario


@dataclass
class Plan:
    """One aircraft's flight as the importer builds it (lat/lon, SI)."""

    acid: str
    actype: str
    t0: float
    lat: float
    lon: float
    hdg: float  # true, deg
    alt: float  # m
    spd: float  # TAS m/s
    where: str
    # waypoints (lat, lon, alt_m or None, spd or None, t_cmd) added by ADDWPT/DEST
    route: list[list] = field(default_factory=list)
    dest: tuple | None = None
    cmds: list[tuple[float, str, float, str]] = field(default_factory=list)  # (t, kind, val, at)
    t_del: float | None = None


@dataclass
class Imported:
    scenario: dict
    report: list[str]
    n_aircraft: int


def _grid_heading(city_proj, lat, lon, true_deg):
    """Counter-clockwise-from-east grid heading [deg] of a true compass heading at a point.

    The projection is conformal: grid azimuth = true azimuth - meridian convergence.
    """
    xy = city_proj.from_latlon(np.array([lat]), np.array([lon]))[0]
    conv = float(city_proj.convergence_deg(np.array([xy[0]]), np.array([xy[1]]))[0])
    return 90.0 - (true_deg - conv)


def to_scenario(path: Path, *, duration_s: float | None = None) -> Imported:
    """Read ``path`` and build a scenario document (a dict ready for YAML)."""
    from airspace.city.geodesy import LocalProjection

    report: list[str] = []
    cmds = read_scn(path, report)
    plans: dict[str, Plan] = {}
    order: list[Plan] = []
    wpts: dict[str, tuple[float, float]] = {}
    run: dict = {}
    sep: dict = {}
    reso: str | None = None
    hold: float | None = None
    mach_below = 1.0  # CASMACHTHR

    def bad(c: Command, msg: str) -> None:
        report.append(f"{c.where}: {c.name}: {msg}")

    def pos_arg(args: list[str], i: int) -> tuple[tuple[float, float] | None, int]:
        """A position at args[i]: a lat,lon pair or a DEFWPT name; (pos, args used)."""
        if i >= len(args) or not args[i]:
            return None, 0
        if args[i].upper() in wpts:
            return wpts[args[i].upper()], 1
        if i + 1 < len(args):
            try:
                return (parse_coord(args[i], "S"), parse_coord(args[i + 1], "W")), 2
            except ArgError:
                pass
        return None, 0

    for c in cmds:
        name, args = c.name, c.args
        if name not in KNOWN and name.upper() in plans and args:  # ACID CMD args
            name, args = args[0].upper(), [c.name, *args[1:]]
            c = Command(c.t_s, name, args, c.where, c.order)
        try:
            if name == "CRE":
                if len(args) < 4:
                    bad(c, "needs acid,type,lat,lon[,hdg,alt,spd]; ignored")
                    continue
                acid = args[0].upper()
                if acid in plans and plans[acid].t_del is None:
                    bad(c, f"{acid} exists already; ignored")
                    continue
                lat, lon = parse_coord(args[2], "S"), parse_coord(args[3], "W")
                hdg = parse_hdg(args[4]) if len(args) > 4 and args[4] else 0.0
                alt = parse_alt(args[5]) if len(args) > 5 and args[5] else 0.0
                spd = parse_spd(args[6], alt, mach_below) if len(args) > 6 and args[6] else 0.0
                p = Plan(acid, args[1].upper(), c.t_s, lat, lon, hdg, alt, spd, c.where)
                if acid in plans:  # created again after a DEL: a new flight
                    acid_new = f"{acid}#{sum(q.acid.split('#')[0] == acid for q in order)}"
                    p.acid = acid_new
                plans[acid] = p
                order.append(p)
            elif name in ("DEL", "DEST", "ORIG", "ADDWPT", "ALT", "SPD", "HDG", "VS"):
                if not args:
                    bad(c, "no aircraft id; ignored")
                    continue
                acid = args[0].upper()
                if name == "DEL" and acid == "ALL":
                    for q in plans.values():
                        if q.t_del is None:
                            q.t_del = c.t_s
                    continue
                p = plans.get(acid)
                if p is None or p.t_del is not None:
                    bad(c, f"no aircraft {args[0]!r} at this time; ignored")
                    continue
                if name == "DEL":
                    p.t_del = c.t_s
                elif name in ("DEST", "ORIG"):
                    pos, used = pos_arg(args, 1)
                    if pos is None:
                        bad(c, f"cannot resolve the position {' '.join(args[1:])!r} (give "
                               "lat,lon or a DEFWPT name); ignored")  # fmt: skip
                        continue
                    if name == "DEST":
                        rest = args[1 + used :]
                        v = parse_spd(rest[0], p.alt, mach_below) if rest and rest[0] else None
                        p.dest = (pos[0], pos[1], v, c.t_s)
                        p.cmds.append((c.t_s, "dest", p.dest, c.where))
                    # ORIG names the departure point: BlueSky does not move the aircraft
                elif name == "ADDWPT":
                    pos, used = pos_arg(args, 1)
                    if pos is None:
                        bad(c, f"cannot resolve the waypoint {' '.join(args[1:])!r} (give "
                               "lat,lon or a DEFWPT name); ignored")  # fmt: skip
                        continue
                    rest = args[1 + used :]
                    alt = parse_alt(rest[0]) if rest and rest[0] else None
                    spd = parse_spd(rest[1], alt if alt is not None else p.alt, mach_below) if (
                        len(rest) > 1 and rest[1]) else None  # fmt: skip
                    if len(rest) > 2 and any(rest[2:]):
                        bad(c, "afterwp/beforewp are not supported; appended at the end")
                    p.route.append([pos[0], pos[1], alt, spd, c.t_s])
                    p.cmds.append((c.t_s, "addwpt", (pos[0], pos[1], alt, spd), c.where))
                elif len(args) < 2 or not args[1]:
                    bad(c, "missing value; ignored")
                elif name == "ALT":
                    p.cmds.append((c.t_s, "alt", parse_alt(args[1]), c.where))
                    if len(args) > 2 and args[2]:
                        p.cmds.append((c.t_s, "vs", abs(float(args[2])) * FPM, c.where))
                elif name == "SPD":
                    p.cmds.append((c.t_s, "spd", (args[1], mach_below), c.where))
                elif name == "HDG":
                    if args[1].upper().endswith("M"):
                        bad(c, "magnetic heading taken as true (no declination model)")
                    p.cmds.append((c.t_s, "hdg", parse_hdg(args[1]), c.where))
                elif name == "VS":
                    p.cmds.append((c.t_s, "vs", abs(float(args[1])) * FPM, c.where))
            elif name == "DEFWPT":
                if len(args) < 3:
                    bad(c, "needs name,lat,lon; ignored")
                    continue
                wpts[args[0].upper()] = (parse_coord(args[1], "S"), parse_coord(args[2], "W"))
            elif name == "DT":
                if len(args) != 1:
                    bad(c, "only the global DT dt is supported; ignored")
                    continue
                run["dt_s"] = float(args[0])
            elif name == "HOLD":
                hold = c.t_s if hold is None else hold
            elif name in ("ASAS", "CDMETHOD"):
                v = args[0].upper() if args else "ON"
                if v not in ("ON", "OFF", "TRUE", "FALSE", "0", "1", "STATEBASED", "ON"):
                    bad(c, f"detection method {args[0]!r}: airspace detects with its own "
                           "state-based CPA on tracks")  # fmt: skip
            elif name == "RESO":
                v = args[0].upper() if args else "MVP"
                if v in ("MVP", "ON"):
                    reso = "mvp"
                elif v in ("OFF", "NONE", "FALSE"):
                    reso = None
                else:
                    bad(c, f"resolution method {args[0]!r} has no airspace plugin; flown "
                           "without resolution")  # fmt: skip
                    reso = None
            elif name == "ZONER":
                sep["horizontal_m"] = float(args[0]) * NM
                if len(args) > 1:
                    bad(c, "per-aircraft zones are not supported; set for all")
            elif name == "ZONEDH":
                sep["vertical_m"] = float(args[0]) * FT
            elif name == "DTLOOK":
                sep["lookahead_s"] = parse_time(args[0])
            elif name == "CASMACHTHR":
                mach_below = min(float(args[0]), 1.0) if args else 1.0
            elif name == "SEED":
                run["seed"] = int(args[0])
            elif name in QUIET:
                pass
            else:
                bad(c, "not supported; ignored")
        except (ArgError, ValueError, IndexError) as exc:
            bad(c, f"{exc}; ignored")
    if not order:
        raise ConfigError(f"{path}:1:1: no aircraft created (no CRE command)")
    guidance = reso or "none"

    # frame: centred on the traffic
    lats = [p.lat for p in order] + [w[0] for p in order for w in p.route]
    lons = [p.lon for p in order] + [w[1] for p in order for w in p.route]
    lats += [p.dest[0] for p in order if p.dest]
    lons += [p.dest[1] for p in order if p.dest]
    lat0 = 0.5 * (min(lats) + max(lats))
    lon0 = 0.5 * (min(lons) + max(lons))
    proj = LocalProjection(lat0, lon0)
    t_last = max([c.t_s for c in cmds] + [0.0])
    dur = duration_s or (hold if hold is not None else None)
    plans_xy = [_resolve(p, proj) for p in order]
    if dur is None:
        ends = [p.t_del if p.t_del is not None else pe for p, pe in
                zip(order, (x["t_plan_end"] for x in plans_xy), strict=True)]  # fmt: skip
        dur = max([t_last, *ends]) + 60.0
        dur = min(dur, max(t_last + 3600.0, 600.0))
    dur = max(dur, 1.0)
    horizon = dur + 60.0
    # fleets: one per aircraft type
    types: dict[str, dict] = {}
    fleets: dict[str, list] = {}
    zmax, xy_all = 0.0, []
    for p, px in zip(order, plans_xy, strict=True):
        key = type_key(p.actype)
        tname = (key or p.actype).lower()
        wps = _finish(px, horizon)
        vmax_here = max([p.spd] + [w[3] for w in wps])
        if key is not None:  # a faster created speed than the table's widens the envelope
            env = dict(TYPES[key])
            env["v_max_mps"] = max(env["v_max_mps"], round(vmax_here + 1e-3, 3))
        else:
            env = fixed_wing(vmax_here)
        old = types.get(tname)
        if old is not None:  # one envelope per type: the widest speed range
            env["v_max_mps"] = max(env["v_max_mps"], old["v_max_mps"])
            if "v_min_mps" in env:
                env["v_min_mps"] = min(env["v_min_mps"], old["v_min_mps"])
        types[tname] = env
        fl = {"id": p.acid, "t_departure_s": round(p.t0, 3),
              "start_m": [round(v, 3) for v in px["start"]],
              "start_speed_mps": round(p.spd, 4),
              "start_heading_deg": round(px["heading"], 6),
              "waypoints": [[round(float(v), 3) for v in w[:3]] + [round(float(w[3]), 4)]
                            for w in wps]}  # fmt: skip
        if p.t_del is not None:
            if p.t_del <= p.t0:
                report.append(f"{p.where}: CRE: {p.acid} is deleted when it is created; skipped")
                continue
            fl["t_end_s"] = round(p.t_del, 3)
        fleets.setdefault(tname, []).append(fl)
        zmax = max(zmax, px["start"][2], *(w[2] for w in wps))
        xy_all.append(px["start"][:2])
        xy_all.extend(w[:2] for w in wps)
    for t in types.values():  # fixed-wing envelopes must accept every created speed
        if t.get("v_min_mps", 0.0) >= t["v_max_mps"]:
            t["v_min_mps"] = 0.5 * t["v_max_mps"]
    xy = np.asarray(xy_all, float)
    ext = 2 * np.abs(xy).max(axis=0) + 2000.0 if len(xy) else np.array([10000.0, 10000.0])
    dt = float(run.get("dt_s", 0.1))
    rates = {k: max(1, round(v / dt)) * dt for k, v in
             {"sense_every_s": 0.5, "detect_every_s": 0.5, "monitor_every_s": 0.2,
              "encounter_every_s": 1.0, "clearance_every_s": 2.0}.items()}  # fmt: skip
    rec = max(1, round(1.0 / dt)) * dt
    # fmt: off
    doc: dict = {
        "description": f"imported from the BlueSky scenario {Path(path).name}",
        "city": {"kind": "none", "origin": {"lat_deg": round(lat0, 9), "lon_deg": round(lon0, 9),
                 "h_m": 0.0}, "extent_m": [float(round(ext[0])), float(round(ext[1]))],
                 "ceiling_m": float(round(max(zmax + 300.0, 600.0)))},
        "run": {"duration_s": round(dur, 3), "dt_s": dt, "record_every_s": rec,
                **({"seed": run["seed"]} if "seed" in run else {})},
        "rates": rates,
        "aircraft_types": types,
        "fleets": [{"name": n, "aircraft": n, "guidance": guidance,
                    "routes": {"kind": "flights", "flights": f}} for n, f in fleets.items()],
    }
    # fmt: on
    if sep:
        s = {"horizontal_m": 300.0, "vertical_m": 60.0, **sep}
        s["nmac_horizontal_m"] = round(min(500 * FT, s["horizontal_m"]), 3)
        s["nmac_vertical_m"] = round(min(100 * FT, s["vertical_m"]), 3)
        doc["separation"] = s
    import json

    doc = json.loads(json.dumps(doc, default=float))  # plain floats for YAML
    return Imported(doc, report, len(order))


def _resolve(p: Plan, proj) -> dict:
    """The flight in the city frame: start, heading, and waypoints with times applied.

    Returns ``{"start", "heading", "wps": [[x, y, z, v, fixed_alt]], "open", "t_plan_end"}``
    where ``open`` says the route ends in a heading to keep (no destination).
    """

    def xy(lat, lon):
        return proj.from_latlon(np.array([lat]), np.array([lon]))[0]

    start = np.array([*xy(p.lat, p.lon), p.alt])
    heading = _grid_heading(proj, p.lat, p.lon, p.hdg)
    # waypoints [x, y, z, v, fixed_alt, tag]; tag "dest"/"land": the destination (over it,
    # then down to the ground), always last, as in BlueSky where ADDWPT inserts before it
    state = {
        "start": start,
        "heading": heading,
        "wps": [],
        "open": True,
        "hdg": heading,
        "v": p.spd,
        "z": p.alt,
    }
    vs = None
    # timed commands: split the route at the predicted position, then change what follows
    for t, kind, val, _where in sorted(p.cmds, key=lambda c: (c[0], c[1] != "vs")):
        if kind == "vs":
            vs = val
            continue
        dt = t - p.t0
        at, k = _predict(state, dt)
        rest = state["wps"][k:]
        done = state["wps"][:k]
        cur_v = rest[0][3] if rest else state["v"]
        if cur_v <= 0:
            cur_v = state["v"]
        z_now = rest[0][2] if rest else state["z"]  # climbs are taken as instantaneous
        here = [at[0], at[1], z_now, cur_v, False]
        prev = np.asarray(done[-1][:2] if done else state["start"][:2], float)
        near = np.hypot(*(np.asarray(at[:2]) - prev)) < 1.0 or (
            bool(rest) and np.hypot(rest[0][0] - at[0], rest[0][1] - at[1]) < 1.0
        )
        split = [] if near else [here]  # no zero-length leg (it would be a hover point)
        if kind == "alt":
            zs = val
            ramp = []
            if vs and cur_v > 0 and abs(zs - z_now) > 1.0:
                # a ramp at the commanded vertical speed: waypoints along the leg being flown
                t_climb = abs(zs - z_now) / vs
                nstep = int(min(6, max(1, math.ceil(t_climb / 10.0))))
                tmp = {**state, "wps": [*split[1:], *rest], "start": np.asarray(here[:3])}
                if not rest:
                    tmp["dir"] = _open_dir(state)
                for i in range(1, nstep + 1):
                    pi, leg = _predict(tmp, t_climb * i / nstep)
                    if leg > 0:  # past the next waypoint: that one takes the new altitude
                        break
                    ramp.append([pi[0], pi[1], z_now + (zs - z_now) * i / nstep, cur_v, True])
            for w in rest:
                if not w[4]:  # ADDWPT altitudes and the landing point keep theirs
                    w[2] = zs
            state["z"] = zs
            state["wps"] = [*done, *split, *ramp, *rest]
        elif kind == "spd":
            vnew = parse_spd(val[0], float(z_now), val[1])
            for w in rest:
                if w[3] > 0:
                    w[3] = vnew
            state["v"] = vnew
            state["wps"] = [*done, *split, *rest]
        elif kind in ("addwpt", "dest"):
            ll = xy(val[0], val[1])
            keep = [w for w in rest if len(w) < 6 or not w[5]]
            dest = [w for w in rest if len(w) >= 6 and w[5]]
            if "hdg_grid" in state:  # a new waypoint resumes navigation after a HDG
                state.pop("hdg_grid")
            if kind == "addwpt":
                z = val[2] if val[2] is not None else (keep[-1][2] if keep else z_now)
                v = val[3] if val[3] is not None else (keep[-1][3] if keep else cur_v)
                keep.append([ll[0], ll[1], z, v, val[2] is not None, ""])
                if val[2] is not None and dest:
                    dest[0][2] = z
            else:
                z = keep[-1][2] if keep else z_now
                v = val[2] if val[2] is not None else (keep[-1][3] if keep else cur_v)
                dest = [[ll[0], ll[1], z, v, False, "dest"], [ll[0], ll[1], 0.0, 0.0, True, "land"]]
                state["open"] = False
            state["wps"] = [*done, *split, *keep, *dest]
        elif kind == "hdg":
            state["hdg"] = val  # true heading; grid conversion below (close enough locally)
            state["wps"] = [*done, *split]
            state["open"] = True
            state["hdg_grid"] = val
            state.pop("dir", None)
    t_end = p.t0 + _duration(state)
    return {**state, "t_plan_end": t_end}


def _legs(state):
    """Polyline points from the start with the speed flown on each leg."""
    pts = [np.asarray(state["start"][:3], float)]
    vs = []
    for w in state["wps"]:
        pts.append(np.asarray(w[:3], float))
        vs.append(w[3] if w[3] > 0 else state["v"])
    return pts, vs


def _open_dir(state):
    """Grid direction (unit xy) flown after the last waypoint of an open route."""
    if state.get("dir") is not None:
        return np.asarray(state["dir"], float)
    if "hdg_grid" in state:
        b = math.radians(state["hdg_grid"])
        return np.array([math.sin(b), math.cos(b)])  # close to the grid heading locally
    pts, _ = _legs(state)
    if len(pts) >= 2:
        d = pts[-1][:2] - pts[-2][:2]
        if np.hypot(*d) > 1e-6:
            return d / np.hypot(*d)
    h = math.radians(state["heading"])
    return np.array([math.cos(h), math.sin(h)])


def _predict(state, dt: float):
    """Where the nominal plan is ``dt`` seconds after its start: (xyz, index of the next wp)."""
    pts, vs = _legs(state)
    t = 0.0
    for i in range(1, len(pts)):
        seg = np.linalg.norm(pts[i][:2] - pts[i - 1][:2])
        v = max(vs[i - 1], 1e-6)
        # a vertical leg (landing) takes its time from a 5 m/s vertical speed
        tl = abs(pts[i][2] - pts[i - 1][2]) / 5.0 if seg < 1e-6 else seg / v
        if t + tl >= dt:
            s = (dt - t) / tl if tl > 0 else 1.0
            return pts[i - 1] + s * (pts[i] - pts[i - 1]), i - 1
        t += tl
    last = pts[-1].copy()
    if state["open"]:
        d = _open_dir(state)
        last[:2] += d * state["v"] * (dt - t)
        last[2] = state["z"]
    return last, len(pts) - 1


def _duration(state) -> float:
    pts, vs = _legs(state)
    t = 0.0
    for i in range(1, len(pts)):
        seg = np.linalg.norm(pts[i][:2] - pts[i - 1][:2])
        t += seg / max(vs[i - 1], 1e-6) if seg > 1e-6 else abs(pts[i][2] - pts[i - 1][2]) / 5.0
    return t


def _finish(px: dict, horizon: float) -> list[list[float]]:
    """Final waypoints ``[x, y, z, v]``: an open route is extended along its last heading."""
    wps = [list(w[:4]) for w in px["wps"]]
    if px["open"]:
        pts, _ = _legs(px)
        d = _open_dir(px)
        v = px["v"]
        reach = max(v * horizon, 5000.0)
        end = pts[-1][:2] + d * reach
        wps.append([float(end[0]), float(end[1]), float(px["z"]), float(v)])
    if not wps:
        h = math.radians(px["heading"])
        s = px["start"]
        wps.append([s[0] + 5000 * math.cos(h), s[1] + 5000 * math.sin(h), s[2], px["v"]])
    return wps


# ------------------------------------------------------------------ writing


def _fmt_t(t: float) -> str:
    h, rem = divmod(max(t, 0.0), 3600.0)
    m, s = divmod(rem, 60.0)
    return f"{int(h):02d}:{int(m):02d}:{s:05.2f}"


def write_scn(path: Path, flights: list[dict], *, header: str = "", guidance: str = "none",
              separation: dict | None = None) -> Path:  # fmt: skip
    """A BlueSky scenario: per flight ``CRE`` at its first point and ``ADDWPT`` per point.

    ``flights``: dicts with ``acid``, ``actype``, ``t0_s``, ``lat``/``lon`` (arrays, deg),
    ``alt_m``, ``tas_mps`` (arrays), ``hdg_deg`` (true, first point), optional ``t_end_s``.
    """
    from airspace.interop.io import atomic_write_text

    out = [f"# {line}" for line in header.splitlines()] if header else []
    out.append("00:00:00.00>ASAS ON")
    if guidance == "mvp":
        out.append("00:00:00.00>RESO MVP")
    if separation:
        out.append(f"00:00:00.00>ZONER {separation['horizontal_m'] / NM:.4f}")
        out.append(f"00:00:00.00>ZONEDH {separation['vertical_m'] / FT:.1f}")
        out.append(f"00:00:00.00>DTLOOK {separation['lookahead_s']:.1f}")
    out.append("00:00:00.00>CASMACHTHR 0")  # low speeds are knots, never Mach
    rows = []
    for f in flights:
        lat, lon, alt, tas = f["lat"], f["lon"], f["alt_m"], f["tas_mps"]
        cas = tas_to_cas(np.asarray(tas), np.asarray(alt)) / KT
        ts = f["t0_s"]
        rows.append((ts, f"{_fmt_t(ts)}>CRE {f['acid']},{f['actype']},{lat[0]:.7f},{lon[0]:.7f},"
                         f"{f['hdg_deg']:.3f},{alt[0] / FT:.1f},{cas[0]:.3f}"))  # fmt: skip
        for i in range(1, len(lat)):
            rows.append((ts, f"{_fmt_t(ts)}>ADDWPT {f['acid']},{lat[i]:.7f},{lon[i]:.7f},"
                             f"{alt[i] / FT:.1f},{cas[i]:.3f}"))  # fmt: skip
        if f.get("t_end_s") is not None:
            rows.append((f["t_end_s"], f"{_fmt_t(f['t_end_s'])}>DEL {f['acid']}"))
    rows.sort(key=lambda r: r[0])
    out.extend(r[1] for r in rows)
    atomic_write_text(Path(path), "\n".join(out) + "\n")
    return Path(path)
