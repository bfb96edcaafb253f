"""Synthetic, physically consistent IMU recordings of a person walking, for tests and demos.

The generator builds a world trajectory p(t) (z up) and a device orientation R(t)
(device -> world) in closed form, each with exact time derivatives, then reads the sensors off
them: acc = R^T (p'' + [0, 0, g]) and gyro = the body angular velocity of R. Nothing is
differentiated numerically, so the samples are the instantaneous values a perfect IMU would
report; only the horizontal path position is integrated (Simpson, error far below 1 um).

Motion: 2 s standing, then straight legs, turns (piecewise-constant yaw rates) and stops, all
joined by C2 ramps so acceleration stays continuous. Gait is a step-phase oscillation (1.6 to
2 Hz) of bounce, surge and sway that fades out when stopping. Per attachment (frame: x along
the walking direction, y left, z up; phone frame: x right, y to the top, z out of the screen):

* handheld: screen up, top forward, pitched 15-40 deg, small hand wobble;
* pocket: phone along the thigh, which swings +-20-30 deg at stride rate about the hip;
* handbag: a 0.3-0.45 m pendulum swinging fore-aft and sideways, phone in arbitrary attitude;
* trolley: lying face up at a random yaw, slightly tilted, no bounce, a faint push rhythm.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ionet.core.recording import ATTACHMENTS, GRAVITY, GroundTruth, Recording

REST_S = 2.0  # standing still at the start: a known initial state, and a static reference
RAMP_S = 0.8  # duration of every speed / yaw-rate transition
# White-noise densities (per sqrt(Hz), sigma = density * sqrt(rate)) and bias spreads typical
# of phone MEMS parts.
ACC_NOISE = 2e-3  # m/s^2/sqrt(Hz)
GYRO_NOISE = 3e-4  # rad/s/sqrt(Hz)
ACC_BIAS = 0.05  # m/s^2
GYRO_BIAS = 3e-3  # rad/s


@dataclass(frozen=True)
class _Jet:
    """A signal with its first two time derivatives, closed under + and * (product rule)."""

    f: np.ndarray
    d1: np.ndarray
    d2: np.ndarray

    def __add__(self, o: _Jet | float) -> _Jet:
        if isinstance(o, _Jet):
            return _Jet(self.f + o.f, self.d1 + o.d1, self.d2 + o.d2)
        return _Jet(self.f + o, self.d1, self.d2)

    __radd__ = __add__

    def __neg__(self) -> _Jet:
        return _Jet(-self.f, -self.d1, -self.d2)

    def __sub__(self, o: _Jet | float) -> _Jet:
        return self + (-o)

    def __mul__(self, o: _Jet | float) -> _Jet:
        if isinstance(o, _Jet):
            return _Jet(
                self.f * o.f,
                self.d1 * o.f + self.f * o.d1,
                self.d2 * o.f + 2 * self.d1 * o.d1 + self.f * o.d2,
            )
        return _Jet(self.f * o, self.d1 * o, self.d2 * o)

    __rmul__ = __mul__


def _sin(j: _Jet) -> _Jet:
    s, c = np.sin(j.f), np.cos(j.f)
    return _Jet(s, c * j.d1, c * j.d2 - s * j.d1**2)


def _cos(j: _Jet) -> _Jet:
    s, c = np.sin(j.f), np.cos(j.f)
    return _Jet(c, -s * j.d1, -s * j.d2 - c * j.d1**2)


def _const(t: np.ndarray, value: float) -> _Jet:
    z = np.zeros_like(t)
    return _Jet(z + value, z, z)


def _oscillation(t: np.ndarray, envelope: _Jet, amp: float, hz: float, phase: float) -> _Jet:
    w = 2 * np.pi * hz
    arg = _Jet(w * t + phase, np.full_like(t, w), np.zeros_like(t))
    return envelope * _sin(arg) * amp


@dataclass(frozen=True)
class _Profile:
    """Piecewise-constant levels joined by quintic (C2) ramps of `RAMP_S` starting at `times`.

    levels[0] holds before times[0] and levels[i + 1] after times[i]; ramps never overlap.
    """

    times: np.ndarray
    levels: np.ndarray

    def __post_init__(self) -> None:
        if len(self.levels) != len(self.times) + 1 or np.any(np.diff(self.times) < RAMP_S):
            raise ValueError("profile needs one more level than times, and times RAMP_S apart")

    def _ramp(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per time: the last ramp started (clipped to 0), its step (0 if none) and x, the
        time since it started in units of RAMP_S."""
        j = np.searchsorted(self.times, t, side="right") - 1
        started = j >= 0
        j = np.maximum(j, 0)
        step = np.where(started, np.diff(self.levels)[j], 0.0)
        x = np.where(started, (t - self.times[j]) / RAMP_S, 0.0)
        return j, step, x

    def jet(self, t: np.ndarray) -> _Jet:
        j, step, x = self._ramp(t)
        u = np.clip(x, 0.0, 1.0)
        s = u**3 * (10 - 15 * u + 6 * u**2)
        ds = 30 * u**2 * (1 - u) ** 2 / RAMP_S
        dds = 60 * u * (1 - u) * (1 - 2 * u) / RAMP_S**2
        return _Jet(self.levels[j] + step * s, step * ds, step * dds)

    def integral(self, t: np.ndarray) -> np.ndarray:
        """Closed-form integral from time 0 (all times are >= 0)."""
        j, step, x = self._ramp(t)
        u = np.clip(x, 0.0, 1.0)
        # Ramp integral in units of RAMP_S: u^6 - 3u^5 + 5u^4/2, reaching 1/2, then linear.
        ramp = u**4 * (u**2 - 3 * u + 2.5) + np.maximum(x - 1.0, 0.0)
        # Integral at each ramp start; a completed ramp lags its new level by RAMP_S / 2.
        gains = self.levels[1:-1] * np.diff(self.times) - np.diff(self.levels)[:-1] * RAMP_S / 2
        at_start = self.levels[0] * self.times[0] + np.concatenate([[0.0], np.cumsum(gains)])
        after = at_start[j] + self.levels[j] * (t - self.times[j]) + step * RAMP_S * ramp
        return np.where(t < self.times[0], self.levels[0] * t, after)


def _schedule(
    rng: np.random.Generator, duration_s: float, max_yaw: float
) -> tuple[_Profile, _Profile]:
    """Speed factor (0 standing, 1 walking) and yaw rate [rad/s], changing together."""
    times: list[float] = []
    speed, yaw = [0.0], [0.0]
    t = REST_S
    while t < duration_s or not times:  # walks shorter than REST_S still get one (unused) ramp
        times.append(t)
        if speed[-1] > 0 and rng.random() < 0.2:  # a stop: no turning on the spot
            speed.append(0.0)
            yaw.append(0.0)
            t += rng.uniform(1.5, 3.0)
            continue
        speed.append(1.0)
        turn = rng.random() < 0.5
        yaw.append(rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 1.0) * max_yaw if turn else 0.0)
        t += rng.uniform(2.5, 7.0)
    tt = np.array(times)
    return _Profile(tt, np.array(speed)), _Profile(tt, np.array(yaw))


def _rot(axis: int, angle: np.ndarray) -> np.ndarray:
    """[N, 3, 3] rotations by `angle` [N] about coordinate axis `axis` (0, 1, 2: x, y, z)."""
    return Rotation.from_euler("xyz"[axis], np.asarray(angle)[:, None]).as_matrix()


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _chain(rotations: list[tuple[int, _Jet]], mount: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R = R_1(a_1) ... R_n(a_n) mount and its body angular velocity, both [N, ...].

    Each factor's rate a_i' about its axis e_i is seen in the body frame through everything to
    its right: omega_body = sum_i (R_{i+1} ... R_n mount)^T e_i a_i'.
    """
    n = len(rotations[0][1].f)
    q = np.broadcast_to(mount, (n, 3, 3)).copy()
    omega = np.zeros((n, 3))
    for axis, angle in reversed(rotations):
        omega += q[:, axis, :] * angle.d1[:, None]  # row `axis` of q = q^T e_axis
        q = _rot(axis, angle.f) @ q
    return q, omega


def _pocket_mount(rng: np.random.Generator) -> np.ndarray:
    """Phone along the thigh, top up or down, screen facing forward, back, in or out."""
    top = np.array([0.0, 0.0, rng.choice([-1.0, 1.0])])
    screen = np.eye(3)[rng.integers(2)] * rng.choice([-1.0, 1.0])
    mount = np.column_stack([np.cross(top, screen), top, screen])
    tilt = [_rot(axis, rng.normal(scale=0.1, size=1))[0] for axis in range(3)]  # loose fit
    return mount @ tilt[0] @ tilt[1] @ tilt[2]


def _seeds(attachment: str, seed: int) -> list[np.random.SeedSequence]:
    """Independent streams for the motion and the sensor noise: toggling noise keeps the motion,
    and each attachment walks its own route for a given seed."""
    return np.random.SeedSequence([seed, ATTACHMENTS.index(attachment)]).spawn(2)


@dataclass
class Trajectory:
    """Ground-truth motion of the device on the sample times.

    p, v, a: [N, 3] world position [m], velocity, acceleration (z up); R: [N, 3, 3]
    device -> world; omega: [N, 3] body angular velocity [rad/s] in the device frame;
    heading: [N] walking direction [rad] from the world x axis.
    """

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    heading: np.ndarray


_Offset = tuple[_Jet, _Jet, _Jet]
_Rotations = list[tuple[int, _Jet]]


def _carriage(
    attachment: str,
    rng: np.random.Generator,
    osc: Callable[[float, float], _Jet],
    psi: _Jet,
    step_hz: float,
    zero: _Jet,
) -> tuple[_Offset, _Rotations, np.ndarray]:
    """Where the phone rides relative to the path (offset in the walking frame), how it turns
    (rotations about axes, in order) and its fixed mount, for one attachment; `osc(amp, hz)`
    is a gait oscillation, `psi` the walking direction."""
    stride_hz = step_hz / 2
    # Body (centre of mass) gait in the walking frame: surge, sway at stride rate, bounce.
    body = (
        osc(rng.uniform(0.01, 0.02), step_hz),
        osc(rng.uniform(0.015, 0.03), stride_hz),
        osc(rng.uniform(0.02, 0.03), step_hz),
    )
    if attachment == "handheld":
        offset = (body[0] * 0.8 + 0.3, body[1] * 0.8 - 0.1, body[2] * 0.8 + 1.2)
        yaw = psi + (-np.pi / 2 + rng.uniform(-0.2, 0.2)) + osc(0.03, stride_hz)
        rotations = [
            (2, yaw),
            (0, osc(0.04, step_hz) + rng.uniform(0.25, 0.7)),
            (1, osc(0.03, stride_hz) + rng.uniform(-0.15, 0.15)),
        ]
        mount = np.eye(3)
    elif attachment == "pocket":
        leg = osc(rng.uniform(0.35, 0.55), stride_hz)
        thigh = 0.25  # hip to pocket [m]
        offset = (body[0] - _sin(leg) * thigh, body[1] - 0.15, body[2] - _cos(leg) * thigh + 0.9)
        rotations = [(2, psi), (1, leg), (0, osc(0.05, stride_hz))]
        mount = _pocket_mount(rng)
    elif attachment == "handbag":
        fore = osc(rng.uniform(0.1, 0.25), stride_hz)
        side = osc(rng.uniform(0.05, 0.12), step_hz)
        strap = rng.uniform(0.3, 0.45)
        # Bob at the end of the strap: Ry(fore) Rx(side) [0, 0, -strap].
        offset = (
            body[0] - _cos(side) * _sin(fore) * strap,
            body[1] + _sin(side) * strap + 0.2,
            body[2] - _cos(side) * _cos(fore) * strap + 1.4,
        )
        twist = osc(0.2, stride_hz) + rng.uniform(-np.pi, np.pi)
        rotations = [(2, psi), (1, fore), (0, side), (2, twist)]
        mount = _random_rotation(rng)
    else:  # trolley: rolls smoothly, only the pushing rhythm shows as a faint surge
        offset = (osc(0.004, step_hz), zero, zero + 0.9)
        rotations = [
            (2, psi + rng.uniform(-np.pi, np.pi)),
            (0, zero + rng.uniform(-0.05, 0.05)),
            (1, zero + rng.uniform(-0.05, 0.05)),
        ]
        mount = np.eye(3)
    return offset, rotations, mount


def trajectory(
    attachment: str, duration_s: float = 60.0, seed: int = 0, rate_hz: float = 100.0
) -> Trajectory:
    """The exact motion `synthesize` reads its sensors from."""
    if attachment not in ATTACHMENTS:
        raise ValueError(f"unknown attachment {attachment!r}; one of {ATTACHMENTS}")
    if not (duration_s > 0 and rate_hz > 0):
        raise ValueError("duration_s and rate_hz must be positive")
    rng = np.random.default_rng(_seeds(attachment, seed)[0])
    trolley = attachment == "trolley"
    n = round(duration_s * rate_hz) + 1
    # Half-step times too, for Simpson's rule on the path velocity.
    fine = np.arange(2 * n - 1) / (2 * rate_hz)
    t = fine[::2]

    step_hz = rng.uniform(1.6, 2.0)
    speed = rng.uniform(0.8, 1.1) if trolley else rng.uniform(0.65, 0.75) * step_hz  # m/s
    moving, yaw_rate = _schedule(rng, duration_s, 0.5 if trolley else 0.8)
    heading0 = rng.uniform(-np.pi, np.pi)

    def walk(tt: np.ndarray) -> tuple[_Jet, _Jet, _Jet]:
        """Walking direction and the path's horizontal velocity (x, y) at times tt."""
        r = yaw_rate.jet(tt)
        psi = _Jet(heading0 + yaw_rate.integral(tt), r.f, r.d1)
        v = moving.jet(tt) * speed
        return psi, v * _cos(psi), v * _sin(psi)

    _, vx, vy = walk(fine)
    h = 1 / rate_hz
    xy = np.zeros((n, 2))
    for col, vel in enumerate((vx.f, vy.f)):
        xy[1:, col] = np.cumsum(h / 6 * (vel[:-2:2] + 4 * vel[1::2] + vel[2::2]))
    psi, vx, vy = walk(t)
    env = moving.jet(t)

    def osc(amp: float, hz: float) -> _Jet:
        return _oscillation(t, env, amp, hz, rng.uniform(0, 2 * np.pi))

    offset, rotations, mount = _carriage(attachment, rng, osc, psi, step_hz, _const(t, 0.0))

    c, s = _cos(psi), _sin(psi)
    px = c * offset[0] - s * offset[1] + _Jet(xy[:, 0], vx.f, vx.d1)
    py = s * offset[0] + c * offset[1] + _Jet(xy[:, 1], vy.f, vy.d1)
    pz = offset[2]
    R, omega = _chain(rotations, mount)
    return Trajectory(
        t=t,
        p=np.column_stack([px.f, py.f, pz.f]),
        v=np.column_stack([px.d1, py.d1, pz.d1]),
        a=np.column_stack([px.d2, py.d2, pz.d2]),
        R=R,
        omega=omega,
        heading=psi.f,
    )


def synthesize(
    attachment: str,
    duration_s: float = 60.0,
    seed: int = 0,
    rate_hz: float = 100.0,
    noise: bool = True,
) -> Recording:
    """A walk for `attachment`; `noise` adds a constant bias and white noise to both sensors.

    The same seed gives the same motion with or without noise.
    """
    traj = trajectory(attachment, duration_s, seed, rate_hz)
    specific = traj.a + np.array([0.0, 0.0, GRAVITY])
    acc = np.einsum("nji,nj->ni", traj.R, specific)  # R^T f, world -> device
    gyro = traj.omega.copy()
    if noise:
        rng = np.random.default_rng(_seeds(attachment, seed)[1])
        root = np.sqrt(rate_hz)
        acc += rng.normal(scale=ACC_BIAS, size=3) + rng.normal(
            scale=ACC_NOISE * root, size=acc.shape
        )
        gyro += rng.normal(scale=GYRO_BIAS, size=3) + rng.normal(
            scale=GYRO_NOISE * root, size=gyro.shape
        )
    return Recording(
        name=f"synthetic/{attachment}/seed{seed}",
        t=traj.t,
        acc=acc,
        gyro=gyro,
        attachment=attachment,
        source="synthetic",
        gt=GroundTruth(t=traj.t, xy=traj.p[:, :2]),
    )
