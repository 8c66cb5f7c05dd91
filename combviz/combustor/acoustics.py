"""The dynamic pressure along the liner + TP duct: a stated 1-D acoustic model.

The study measured the dynamic pressure at one place only, the fuel-nozzle (head) end: 12.4 kPa
peak-to-peak at 175 Hz (combustor-data.md, "Loads"); it gives neither the amplitudes nor the
phases at the TP inlet (F2) and the aft frame (F3).  Two models, ``operating_point.acoustics.
model``:

``"standing"`` (default): the linear 1-D acoustic field of the gas column from the head (s = 0)
to the aft frame (s = x_tp1), at the drive frequency of each harmonic.  The duct is a chain of
uniform segments, each of length l, area A, speed of sound c = sqrt(gamma R T) and specific
impedance rho c = gamma P / c (the mean pressure P is common to every segment and cancels from
every ratio returned here).  With the state (p, U), U = A u the volume velocity (p, U continuous
at an area or temperature step), a segment maps (e^{+i omega t}, k = omega / c, Z = rho c / A)::

    p(l) =  cos(kl) p(0) - i Z sin(kl) U(0)
    U(l) = -i sin(kl) p(0) / Z + cos(kl) U(0)

(Munjal, *Acoustics of Ducts and Mufflers*, 2nd ed., ch. 2; Rienstra & Hirschberg, *An
Introduction to Acoustics*, sec. 4.)  Mean-flow convection (M ~ 0.02 in the liner, ~0.2 at the
aft frame) and the flame's entropy waves are neglected; the reflection at the exit carries the
nozzle's flow effect.

End conditions:

* head (dome, end cover, fuel nozzle): acoustically closed, U = 0 - a pressure antinode;
* exit (first-stage nozzle), the reflection coefficient R = p-/p+ at the exit plane
  (p = p+ + p-, Z U = p+ - p-): ``exit_condition = "choked"`` the compact choked nozzle of
  Marble & Candel (J. Sound Vib. 55, 1977), R = (1 - (gamma-1) M / 2) / (1 + (gamma-1) M / 2)
  with M the Mach number entering the nozzle (acoustically nearly closed: R = 0.95 at M = 0.17);
  ``"closed"`` R = 1; ``"open"`` R = -1 (a pressure release, the limit of an unchoked exit into
  a large plenum); ``exit_reflection`` gives R directly (-1..1).

Shape (``operating_point.acoustics.shape``):

* ``"forced"`` (default): the forced response at the drive frequency.  The pulsation is driven
  by the flame's unsteady heat release, acoustically a compact volume source at ``source_x_m``
  from the head: upstream of it the field satisfies the head's U = 0, downstream the exit's R,
  and p is continuous at the source (its strength is the jump in U).  The solution exists at any
  frequency and is scaled to the measured head pressure.  Chosen because the drive frequency is
  measured and the natural modes of a duct with assumed lengths and temperatures are not: near a
  mode the forced shape is that mode's.
* ``"mode"``: the duct's natural mode nearest the drive frequency (complex when |R| < 1),
  scaled to the head amplitude: the shape the pulsation would have if 175 Hz were that mode.

``"travelling"``: the previous assumption, a wave travelling from the head without reflection:
amplitude ratio 1 and delay omega s / c (liner gas to the TP inlet, TP gas beyond).

A station's (amplitude ratio, phase) is |p(s) / p(0)| and the delay -arg(p(s) / p(0)): the load
there is ratio x p_head sin(omega t - phase).  On a standing mode with real end conditions the
phase is 0 or pi; a lossy exit (|R| < 1) makes it anything.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

# mean pressure of the specific impedance rho c = gamma P / c: it cancels from every pressure
# ratio (only the ratios of rho c between segments enter); compressor discharge 1.19 MPa
# (reference), written down only so the volume velocities have a physical scale
P_MEAN_PA = 1.19e6
# the TP's area varies from its inlet bore to the aft frame: a chain of this many uniform
# segments (from 32 to 256 segments the station ratios change by 2e-4 relative on the MS9E and
# 1.4e-3 at the MS9E-U's F2, which sits near a pressure node; the phases by < 1.2e-3 rad)
TP_SEGMENTS = 32


@dataclass(frozen=True)
class Duct:
    """A chain of uniform segments from the head end (s = 0)."""

    lengths_m: np.ndarray
    areas_m2: np.ndarray
    sound_speeds_m_s: np.ndarray
    gamma: float = 1.3

    def __post_init__(self):
        n = len(self.lengths_m)
        if not (len(self.areas_m2) == len(self.sound_speeds_m_s) == n and n > 0):
            raise ValueError("duct: lengths_m, areas_m2 and sound_speeds_m_s need one value per "
                             "segment")
        if (np.any(np.asarray(self.lengths_m) <= 0) or np.any(np.asarray(self.areas_m2) <= 0)
                or np.any(np.asarray(self.sound_speeds_m_s) <= 0)):
            raise ValueError("duct: every segment length, area and speed of sound must be > 0")

    @property
    def length_m(self) -> float:
        return float(np.sum(self.lengths_m))

    @property
    def ends_m(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(self.lengths_m)])

    def impedance(self, i: int) -> float:
        """Z = rho c / A of segment i (Pa s / m^3), rho c = gamma P / c."""
        return self.gamma * P_MEAN_PA / self.sound_speeds_m_s[i] / self.areas_m2[i]


def sound_speed(temperature_k, gamma: float, gas_constant_j_per_kg_k: float):
    """c = sqrt(gamma R T) (m/s) of an ideal gas at T (K)."""
    return np.sqrt(gamma * gas_constant_j_per_kg_k * np.asarray(temperature_k, float))


def choked_exit_reflection(mach, gamma: float):
    """Reflection coefficient R = p-/p+ of a compact choked nozzle for an incident acoustic wave
    (Marble & Candel 1977, J. Sound Vib. 55: 225-243; no entropy wave):
    R = (1 - (gamma - 1) M / 2) / (1 + (gamma - 1) M / 2), M the Mach number entering the nozzle
    (dimensionless).  R -> 1 (closed) as M -> 0."""
    m = np.asarray(mach, float)
    return (1.0 - 0.5 * (gamma - 1.0) * m) / (1.0 + 0.5 * (gamma - 1.0) * m)


def _segment(k: complex, z: float, length: float) -> np.ndarray:
    c, s = cmath.cos(k * length), cmath.sin(k * length)
    return np.array([[c, -1j * z * s], [-1j * s / z, c]], dtype=complex)


def field(duct: Duct, omega: complex, state0, s_m, *, s0_m: float = 0.0) -> np.ndarray:
    """(p, U) at the positions ``s_m`` (m from the head) of the field whose state at s0_m is
    ``state0`` = (p, U): the segments' transfer matrices, marched either way from s0_m.
    Returns an array (len(s_m), 2), complex."""
    ends = duct.ends_m
    s_arr = np.atleast_1d(np.asarray(s_m, float))
    out = np.empty((len(s_arr), 2), dtype=complex)
    st0 = np.asarray(state0, dtype=complex)
    for j, s in enumerate(s_arr):
        if s < -1e-12 or s > ends[-1] + 1e-9:
            raise ValueError(f"duct: position {s:.4g} m is outside the duct 0..{ends[-1]:.4g} m")
        lo, hi = (s0_m, s) if s >= s0_m else (s, s0_m)
        m = np.eye(2, dtype=complex)
        for i in range(len(duct.lengths_m)):
            a, b = max(lo, ends[i]), min(hi, ends[i + 1])
            if b > a:
                seg = _segment(omega / duct.sound_speeds_m_s[i], duct.impedance(i), b - a)
                m = seg @ m  # composed from lo to hi
        out[j] = m @ st0 if s >= s0_m else np.linalg.solve(m, st0)
    return out


def exit_state(duct: Duct, reflection: complex) -> np.ndarray:
    """(p, U) at the exit of a unit incident wave p+ = 1: p = 1 + R, Z U = 1 - R."""
    z_exit = duct.impedance(len(duct.lengths_m) - 1)
    return np.array([1.0 + reflection, (1.0 - reflection) / z_exit], dtype=complex)


def forced_response(duct: Duct, frequency_hz: float, reflection: complex, source_m: float, s_m
                    ) -> np.ndarray:
    """p(s) / p(0) of the field at ``frequency_hz`` driven by a compact volume source at
    ``source_m``: U = 0 at the head, the exit reflection R, p continuous at the source."""
    omega = 2 * math.pi * frequency_hz
    if not 0.0 <= source_m < duct.length_m:
        raise ValueError(f"duct: the source at {source_m:.4g} m is outside the duct "
                         f"0..{duct.length_m:.4g} m")
    end = duct.length_m
    up_src = field(duct, omega, (1.0, 0.0), [source_m])[0, 0]
    down_src = field(duct, omega, exit_state(duct, reflection), [source_m], s0_m=end)[0, 0]
    if abs(up_src) < 1e-9 or abs(down_src) < 1e-9 * abs(exit_state(duct, reflection)[0] + 1):
        raise ValueError(f"duct: a pressure node at the source ({source_m:.4g} m) at "
                         f"{frequency_hz:.4g} Hz: the head pressure cannot drive it")
    s_arr = np.atleast_1d(np.asarray(s_m, float))
    p = np.empty(len(s_arr), dtype=complex)
    up = s_arr <= source_m
    if np.any(up):
        p[up] = field(duct, omega, (1.0, 0.0), s_arr[up])[:, 0]
    if np.any(~up):
        scale = up_src / down_src
        down = field(duct, omega, exit_state(duct, reflection), s_arr[~up], s0_m=end)
        p[~up] = scale * down[:, 0]
    return p


def _exit_from_head(duct: Duct, omega) -> tuple[np.ndarray, np.ndarray]:
    """(p, U) at the exit of the field with p = 1, U = 0 at the head, for an array of (complex)
    angular frequencies at once (the segment matrices applied elementwise)."""
    w = np.atleast_1d(np.asarray(omega, dtype=complex))
    if len(w) <= 16:  # a few frequencies (bisection, secant): plain complex arithmetic is faster
        zs = [duct.impedance(i) for i in range(len(duct.lengths_m))]
        segs = list(zip(duct.lengths_m / duct.sound_speeds_m_s, zs, strict=True))
        ps, us = [], []
        for om in w.tolist():
            p, u = 1.0 + 0j, 0j
            for tau, z in segs:
                c, sn = cmath.cos(om * tau), cmath.sin(om * tau)
                p, u = c * p - 1j * z * sn * u, -1j * sn * p / z + c * u
            ps.append(p)
            us.append(u)
        return np.array(ps), np.array(us)
    p, u = np.ones_like(w), np.zeros_like(w)
    for i, length in enumerate(duct.lengths_m):
        kl = w / duct.sound_speeds_m_s[i] * length
        c, sn, z = np.cos(kl), np.sin(kl), duct.impedance(i)
        p, u = c * p - 1j * z * sn * u, -1j * sn * p / z + c * u
    return p, u


def exit_mismatch(duct: Duct, omega, reflection: complex):
    """The exit condition's residual of the field with p = 1, U = 0 at the head:
    p (1 - R) - Z U (1 + R), zero at a natural frequency (array in, array out)."""
    p, u = _exit_from_head(duct, omega)
    return p * (1.0 - reflection) - duct.impedance(len(duct.lengths_m) - 1) * u * (1.0 + reflection)


_MODES_CACHE: dict = {}


def natural_frequencies(duct: Duct, reflection: complex, f_max_hz: float, *, step_hz: float = 1.0
                        ) -> list[complex]:
    """Cached by the duct and the arguments (one build asks for the same modes up to three
    times: F2, F3, the summary); see ``_natural_frequencies``."""
    key = (tuple(duct.lengths_m), tuple(duct.areas_m2), tuple(duct.sound_speeds_m_s), duct.gamma,
           complex(reflection), float(f_max_hz), float(step_hz))
    if key not in _MODES_CACHE:
        if len(_MODES_CACHE) > 256:
            _MODES_CACHE.clear()
        _MODES_CACHE[key] = _natural_frequencies(duct, reflection, f_max_hz, step_hz=step_hz)
    return list(_MODES_CACHE[key])


def _natural_frequencies(duct: Duct, reflection: complex, f_max_hz: float, *, step_hz: float = 1.0
                         ) -> list[complex]:
    """The natural frequencies (Hz, complex: the imaginary part is the decay rate / 2 pi, > 0 when
    the exit absorbs) below ``f_max_hz`` with a closed head and the exit reflection R.  The
    lossless duct's (R -> +1 or -1 by the sign of R) real roots are bracketed on a grid of
    ``step_hz`` and bisected, then followed to R by a complex secant iteration."""
    r = complex(reflection)
    r0 = 1.0 if r.real >= 0 else -1.0

    def part(f):  # lossless: p real, U imaginary on the real axis
        g = exit_mismatch(duct, 2 * math.pi * np.asarray(f, float), r0)
        return g.imag if r0 > 0 else g.real

    fs = np.arange(step_hz, f_max_hz + step_hz, step_hz)
    g = part(fs)
    idx = np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]
    a, b = fs[idx], fs[idx + 1]
    ga = g[idx]
    for _ in range(60):  # bisection of every bracket at once
        mid = 0.5 * (a + b)
        gm = part(mid)
        same = np.sign(gm) == np.sign(ga)
        a, ga, b = np.where(same, mid, a), np.where(same, gm, ga), np.where(same, b, mid)
    roots = []
    for f0 in 0.5 * (a + b):
        f = complex(f0)
        if r != r0:
            f = _secant(lambda z: complex(exit_mismatch(duct, 2 * math.pi * z, r)[0]), f,
                        f * (1 + 1e-3) + 0.1j)
        roots.append(f)
    return roots


def _secant(fun, x0: complex, x1: complex, tol: float = 1e-10, it: int = 100) -> complex:
    f0, f1 = fun(x0), fun(x1)
    for _ in range(it):
        if f1 == f0:
            break
        x2 = x1 - f1 * (x1 - x0) / (f1 - f0)
        x0, f0, x1, f1 = x1, f1, x2, fun(x2)
        if abs(x1 - x0) < tol * max(1.0, abs(x1)):
            return x1
    if abs(f1) > 1e-6 * max(1.0, abs(fun(complex(x1.real)))):
        raise ValueError("duct: the natural frequency did not converge")
    return x1


def mode_shape(duct: Duct, frequency_hz: complex, s_m) -> np.ndarray:
    """p(s) / p(0) of the closed-head field at (complex) ``frequency_hz``: at a natural frequency,
    that mode's shape."""
    return field(duct, 2 * math.pi * complex(frequency_hz), (1.0, 0.0), s_m)[:, 0]


# ------------------------------------------------------------------------ the combustor's duct


def duct_positions(spec) -> dict[str, float]:
    """The acoustic stations along the duct centreline (m from the head): F1 the head, F2 the TP
    inlet face (x_tp0, inside the liner's gas where the liner overlaps the TP), the liner exit
    (the area step), F3 the aft frame (the duct's exit)."""
    L, T = spec.liner, spec.transition_piece
    x_tp0 = L.length_m - T.overlap_m
    return {"F1": 0.0, "F2": x_tp0, "liner_exit": L.length_m, "F3": x_tp0 + T.length_m}


def combustor_duct(spec) -> Duct:
    """The liner + TP gas column of a combustor spec: the liner (area ``a1_m2``, the liner gas
    temperature) from the head to its aft end; the TP (the TP gas temperature) from there to the
    aft frame, its area varying linearly from the inlet bore (pi r_bore^2, as F2's area) to the
    aft frame (height x 2 pi r / cans, as F3's) in ``TP_SEGMENTS`` uniform segments.  The
    ``acoustics.*_temperature_offset_k`` shift both gas temperatures (their uncertainty)."""
    L, T, hula, op = spec.liner, spec.transition_piece, spec.hula, spec.operating_point
    pos = duct_positions(spec)
    r_bore = L.diameter_m / 2 + L.wall_thickness_m + hula.finger_height_m + hula.sphere_radius_m
    a_in = op.a1_m2 * op.a2_ratio if op.a2_ratio is not None else math.pi * r_bore**2
    exit_w = 2 * math.pi * T.exit_mean_radius_m / spec.installation.cans
    a_out = op.a1_m2 * op.a3_ratio if op.a3_ratio is not None else T.aft_frame_height_m * exit_w
    c_l, c_t = (float(sound_speed(t, op.gamma, op.gas_constant_j_per_kg_k))
                for t in gas_temperatures_k(spec))
    l_tp = pos["F3"] - pos["liner_exit"]
    if l_tp <= 0:
        raise ValueError("the TP ends before the liner's aft end (transition_piece.length_m <= "
                         "overlap_m)")
    frac = (np.arange(TP_SEGMENTS) + 0.5) / TP_SEGMENTS
    lengths = np.concatenate([[L.length_m], np.full(TP_SEGMENTS, l_tp / TP_SEGMENTS)])
    areas = np.concatenate([[op.a1_m2], a_in + (a_out - a_in) * frac])
    speeds = np.concatenate([[c_l], np.full(TP_SEGMENTS, c_t)])
    return Duct(lengths, areas, speeds, op.gamma)


def gas_temperatures_k(spec) -> tuple[float, float]:
    """(liner, TP) gas temperatures of the acoustic model (K): the operating point's, shifted by
    the acoustics' offsets; an input error names the key if one falls to 0 K or below."""
    op = spec.operating_point
    ac = op.acoustics
    t_l = op.liner_gas_temperature_k + ac.liner_temperature_offset_k
    t_t = op.tp_gas_temperature_k + ac.tp_temperature_offset_k
    for t, key in ((t_l, "liner"), (t_t, "tp")):
        if t <= 0:
            raise ValueError(f"operating_point.acoustics.{key}_temperature_offset_k leaves the "
                             f"{key} gas at {t:.4g} K; expected a temperature > 0 K")
    return t_l, t_t


def exit_reflection(spec) -> complex:
    """R at the exit: ``exit_reflection`` if given, else by ``exit_condition``."""
    op = spec.operating_point
    ac = op.acoustics
    if ac.exit_reflection is not None:
        return complex(ac.exit_reflection)
    if ac.exit_condition == "closed":
        return 1.0 + 0j
    if ac.exit_condition == "open":
        return -1.0 + 0j
    return complex(float(choked_exit_reflection(ac.exit_mach, op.gamma)))


def station_pressure(spec, s_m: float, frequency_hz: float | None = None) -> tuple[float, float]:
    """(amplitude ratio |p(s)/p(0)|, phase delay -arg(p(s)/p(0)) in rad) of the dynamic pressure
    at ``s_m`` (m from the head along the duct centreline) at ``frequency_hz`` (default: the first
    harmonic), by ``operating_point.acoustics.model``."""
    op = spec.operating_point
    ac = op.acoustics
    harm = op.dynamic_pressure.harmonics
    if frequency_hz is None:
        frequency_hz = harm[0].frequency_hz if harm else 0.0
    if frequency_hz <= 0 or s_m <= 0:
        return 1.0, 0.0
    if ac.model == "travelling":
        pos = duct_positions(spec)
        c_l, c_t = (float(sound_speed(t, op.gamma, op.gas_constant_j_per_kg_k))
                    for t in gas_temperatures_k(spec))
        x0 = pos["F2"]
        delay = s_m / c_l if s_m <= x0 else x0 / c_l + (s_m - x0) / c_t
        return 1.0, 2 * math.pi * frequency_hz * delay
    duct = combustor_duct(spec)
    if ac.shape == "mode":
        f_n = nearest_mode(spec, frequency_hz, duct=duct)
        p = mode_shape(duct, f_n, [s_m])[0]
    else:
        if ac.source_x_m >= duct.length_m:
            raise ValueError(f"operating_point.acoustics.source_x_m = {ac.source_x_m:.4g} m is "
                             f"beyond the duct's exit at {duct.length_m:.4g} m; expected the flame "
                             "inside the liner (0.05-0.40 m from the head)")
        p = forced_response(duct, frequency_hz, exit_reflection(spec), ac.source_x_m, [s_m])[0]
    return float(abs(p)), float(-cmath.phase(p))


def nearest_mode(spec, frequency_hz: float, *, duct: Duct | None = None) -> complex:
    """The duct's natural frequency (Hz, complex) nearest ``frequency_hz``."""
    duct = duct or combustor_duct(spec)
    f_max = max(1000.0, 4.0 * frequency_hz + 200.0)
    modes = natural_frequencies(duct, exit_reflection(spec), f_max)
    if not modes:
        raise ValueError(f"the liner + TP duct has no natural mode below {f_max:.4g} Hz")
    return min(modes, key=lambda f: abs(f.real - frequency_hz))


def summary(spec) -> dict:
    """What the run records about the acoustic model (meta.pressure_loads.acoustics)."""
    op = spec.operating_point
    ac = op.acoustics
    out = {"model": ac.model}
    if ac.model == "travelling":
        return out
    duct = combustor_duct(spec)
    r = exit_reflection(spec)
    modes = natural_frequencies(duct, r, 1000.0)
    out.update({"shape": ac.shape, "exit_reflection": [r.real, r.imag],
                "source_x_m": ac.source_x_m if ac.shape == "forced" else None,
                "natural_frequencies_hz": [[f.real, f.imag] for f in modes[:4]],
                "duct_length_m": duct.length_m})
    return out
