"""The inlet: the ventricular pressure P_V(t) as a smoothed, periodic Fourier series.

Pipeline (the authors' ``series_and_smooth.m``, done exactly instead of by quadrature):

1. A trace: a CSV of (t in s, p in mmHg), read as the piecewise-linear interpolant of its samples on
   one period [t_0, t_0 + L) (times shifted so that t_0 = 0), periodically extended; or the authors'
   coefficient file (line 1 N, line 2 period L, line 3 a0, then N lines "a_n b_n", mmHg).
2. Fourier coefficients of the piecewise-linear trace, in closed form (each segment integrated
   exactly), in the convention

       p(t) = a0 + sum_{n=1..N} a_n cos(2 pi n t / L) + b_n sin(2 pi n t / L)

   with a0 the mean (not halved). This is the authors' convention: their MATLAB evaluates
   ``a_0 + sum(a_n cos + b_n sin)`` and their C++ reader adds ``a_n[0] cos(0)``.
3. Smoothing by periodic convolution with the normalized cosine bump of radius r,
   bump(s) = (1 + cos(pi s / r)) / (2 r) for |s| < r (integral 1; the authors' (1/h)(2/pi) cos^2(s/h)
   with h = 2r/pi is the same function). Convolution multiplies the n-th coefficient by the bump's
   Fourier transform at w_n = 2 pi n / L, which in closed form is, with x = w r,

       B(x) = sin(x)/x * pi^2 / (pi^2 - x^2),        B(0) = 1, B(pi) = 1/2.

4. Truncation to N terms (600 by default), and time scaling: the series keeps its coefficients and
   takes the simulated cycle as its period, t_source = t (L / cycle) (the authors' ``t_scaled``).

The coefficient file is read as it is (it already holds a smoothed series); ``smoothing_radius_s``
applies to CSV traces. Pressures are in mmHg only at the file edges: the API gives dyn/cm^2.

Note on the authors' C++ reader (``fourier_series_data``): it reads N, L, a0 and then only N - 1
pairs (its loop starts at j = 1 and stops before N), so of the N pairs their MATLAB writes, the last
is ignored. zfwarp reads all N pairs, as the file format says; after smoothing the N-th term is
tiny (below 1e-9 mmHg for the shipped reconstruction), so the difference is immaterial.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zfwarp.config.errors import ConfigError
from zfwarp.config.units import DYN_CM2_PER_MMHG

DEFAULT_CYCLE_S = 0.32
DEFAULT_RADIUS_S = 0.025
DEFAULT_TERMS = 600


# -- the bump ------------------------------------------------------------------------------------
def cosine_bump(s, radius_s: float):
    """bump(s) = (1 + cos(pi s / r)) / (2 r) for |s| < r, else 0 (integral 1)."""
    s = np.asarray(s, dtype=float)
    return np.where(np.abs(s) < radius_s, (1.0 + np.cos(np.pi * s / radius_s)) / (2.0 * radius_s), 0.0)


def cosine_bump_transform(omega, radius_s: float):
    """B(w) = integral bump(s) exp(-i w s) ds = sinc(x) pi^2/(pi^2 - x^2), x = w r (real, even).

    Derivation: B = (1/2r) [int_{-r}^{r} cos(ws) ds + int_{-r}^{r} cos(pi s/r) cos(ws) ds]
                  = (1/2r) [2 sin(x)/w - 2 w sin(x)/(w^2 - pi^2/r^2)]  =  sin(x)/x * pi^2/(pi^2 - x^2).
    Evaluated as sinc(x) pi^2/(pi^2 - x^2) for x <= pi/2 and as pi^2 sinc(pi - x)/(x (pi + x)) beyond
    (sin x = sin(pi - x)), which has no 0/0 at x = pi (B = 1/2 there).
    """
    x = np.abs(np.asarray(omega, dtype=float)) * radius_s
    near = x <= 0.5 * np.pi
    xs = np.where(near, x, 0.0)
    xf = np.where(near, np.pi, x)
    b_near = np.sinc(xs / np.pi) * np.pi ** 2 / (np.pi ** 2 - xs ** 2)
    b_far = np.pi ** 2 * np.sinc((np.pi - xf) / np.pi) / (xf * (np.pi + xf))
    return np.where(near, b_near, b_far)


# -- exact Fourier coefficients of a piecewise-linear periodic trace ---------------------------------
def _dsinc(theta):
    """d/dtheta (sin theta / theta), stable near 0."""
    theta = np.asarray(theta, dtype=float)
    small = np.abs(theta) < 1e-2
    ts = np.where(small, 0.0, theta)
    direct = (ts * np.cos(ts) - np.sin(ts)) / np.where(small, 1.0, ts) ** 2
    t2 = theta * theta
    series = -theta / 3.0 + theta * t2 / 30.0 - theta * t2 * t2 / 840.0
    return np.where(small, series, direct)


def piecewise_linear_fourier(t_s, p, period_s: float, n_terms: int):
    """(a0, a[1..N], b[1..N]) of the periodic piecewise-linear interpolant of (t, p) on [t_0, t_0+L].

    ``t_s`` must be increasing with t_s[-1] - t_s[0] == period_s (the last sample closes the period;
    if p[-1] != p[0] the periodic extension has a jump at t_0, integrated as it stands). Each segment
    [t_j, t_j+1] with midpoint m, half-width d, mean value pbar and slope s contributes exactly

        int (pbar + s u) exp(-i w (m + u)) du = 2d exp(-i w m) [pbar sinc(w d) + i s d sinc'(w d)].
    """
    t = np.asarray(t_s, dtype=float) - float(t_s[0])
    p = np.asarray(p, dtype=float)
    dt = np.diff(t)
    mid = 0.5 * (t[1:] + t[:-1])
    half = 0.5 * dt
    pbar = 0.5 * (p[1:] + p[:-1])
    slope = np.diff(p) / dt
    a0 = float(np.sum(pbar * dt) / period_s)
    n = np.arange(1, n_terms + 1, dtype=float)
    a = np.empty(n_terms)
    b = np.empty(n_terms)
    block = max(1, 2_000_000 // max(len(dt), 1))  # bound the (terms x segments) work array
    for lo in range(0, n_terms, block):
        w = 2.0 * np.pi * n[lo:lo + block, None] / period_s
        theta = w * half[None, :]
        inner = np.sinc(theta / np.pi) * pbar[None, :] + 1j * slope[None, :] * half[None, :] * _dsinc(theta)
        c = np.sum(dt[None, :] * np.exp(-1j * w * mid[None, :]) * inner, axis=1) / period_s
        a[lo:lo + block] = 2.0 * c.real
        b[lo:lo + block] = -2.0 * c.imag
    return a0, a, b


def smooth_coefficients(a, b, period_s: float, radius_s: float):
    """Coefficients of the series convolved with the cosine bump (a0 is unchanged: B(0) = 1)."""
    if radius_s <= 0.0:
        return np.array(a, dtype=float), np.array(b, dtype=float)
    n = np.arange(1, len(a) + 1, dtype=float)
    factor = cosine_bump_transform(2.0 * np.pi * n / period_s, radius_s)
    return np.asarray(a) * factor, np.asarray(b) * factor


# -- files ----------------------------------------------------------------------------------------
#: The header line by which a waveform file declares the run metrics its curve was fitted to (their
#: summary keys, comma-separated, or ``none``): those are calibrated, every other metric a prediction.
CALIBRATION_TARGETS = "calibration_targets"


def calibration_line(targets) -> str:
    return f"# {CALIBRATION_TARGETS} = {', '.join(targets) or 'none'}"


def read_calibration_targets(path) -> tuple[str, ...] | None:
    """The metrics a waveform file declares as its calibration targets; None where it declares none
    (a coefficient file, a trace from elsewhere): then no comparison can say what is predicted."""
    for raw in _read_lines(Path(path)):
        name, _, value = raw.lstrip("#").strip().partition(" = ")
        if raw.startswith("#") and name == CALIBRATION_TARGETS:
            return tuple(k.strip() for k in value.split(",") if k.strip() and k.strip() != "none")
    return None


def _read_lines(path: Path) -> list[str]:
    try:
        return path.read_text().splitlines()
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such waveform file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, expected a waveform file (.csv or coefficients)") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file, expected a waveform file (.csv or coefficients)") from None
    except OSError as err:  # no permission, an I/O error
        raise ConfigError(f"{path}: cannot read the waveform file ({err.strerror or err})") from None


def read_trace_csv(path) -> tuple[np.ndarray, np.ndarray]:
    """(t in s, p in mmHg) from a CSV: two comma-separated columns, '#' comments and blank lines
    skipped, one non-numeric header line may come before the data. Checks: at least 2 samples, times
    finite and strictly increasing, pressures finite."""
    path = Path(path)
    times, values = [], []
    header_seen = False
    last_line = 0
    for number, raw in enumerate(_read_lines(path), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = [f.strip() for f in line.split(",")]
        try:
            numbers = [float(f) for f in fields]
        except ValueError:
            if not header_seen and not times:
                header_seen = True
                continue
            raise ConfigError(f"{path}:{number}: {raw.strip()!r}: expected two numbers 't_s, p_mmhg'") from None
        if len(numbers) != 2:
            raise ConfigError(f"{path}:{number}: {raw.strip()!r}: expected two numbers 't_s, p_mmhg', "
                              f"got {len(numbers)} fields")
        if not all(math.isfinite(v) for v in numbers):
            raise ConfigError(f"{path}:{number}: {raw.strip()!r}: expected finite numbers")
        if times and numbers[0] <= times[-1]:
            raise ConfigError(f"{path}:{number}: t = {numbers[0]!r} s after t = {times[-1]!r} s: expected "
                              f"strictly increasing times")
        times.append(numbers[0])
        values.append(numbers[1])
        last_line = number
    if len(times) < 2:
        raise ConfigError(f"{path}:{max(last_line, 1)}: {len(times)} sample(s): expected at least 2 "
                          f"rows 't_s, p_mmhg'")
    return np.array(times), np.array(values)


def _one_period(path: Path, t: np.ndarray, p: np.ndarray, period_s: float | None):
    """Cut the trace to [t_0, t_0 + L] (L = its span if not given), interpolating the end sample."""
    span = t[-1] - t[0]
    if period_s is None:
        return t, p, span
    if span < period_s * (1.0 - 1e-9):
        raise ConfigError(f"{path}: times span {t[0]!r} to {t[-1]!r} s ({span:.6g} s): expected at least "
                          f"one period of {period_s:.6g} s")
    end = t[0] + period_s
    keep = t < end - 1e-12 * period_s
    t_cut = np.append(t[keep], end)
    p_cut = np.append(p[keep], np.interp(end, t, p))
    return t_cut, p_cut, period_s


def read_coefficient_file(path):
    """(period_s, a0, a, b) in mmHg from the authors' format; every malformed line is a ConfigError."""
    path = Path(path)
    lines = [(i, raw.strip()) for i, raw in enumerate(_read_lines(path), start=1) if raw.strip()]

    def numbers(k, count, what):
        if k >= len(lines):
            last = lines[-1][0] if lines else 0
            raise ConfigError(f"{path}:{last + 1}: file ends early: expected {what}")
        number, text = lines[k]
        fields = text.split()
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise ConfigError(f"{path}:{number}: {text!r}: expected {what}") from None
        if len(values) != count or not all(math.isfinite(v) for v in values):
            raise ConfigError(f"{path}:{number}: {text!r}: expected {what}")
        return values

    (n_value,) = numbers(0, 1, "N, the number of coefficient pairs (an integer >= 1)")
    if n_value != int(n_value) or n_value < 1:
        raise ConfigError(f"{path}:{lines[0][0]}: {lines[0][1]!r}: expected N, the number of coefficient "
                          f"pairs (an integer >= 1)")
    n_terms = int(n_value)
    (period,) = numbers(1, 1, "the period L in s (a number > 0)")
    if period <= 0.0:
        raise ConfigError(f"{path}:{lines[1][0]}: {lines[1][1]!r}: expected the period L in s (a number > 0)")
    (a0,) = numbers(2, 1, "a0 in mmHg (one number)")
    # pair by pair, so that a wrong (huge) N ends at the file's end rather than in allocating N pairs
    pairs = [numbers(3 + j, 2, f"'a_{j + 1} b_{j + 1}' (two numbers; N = {n_terms} pairs)") for j in range(n_terms)]
    a, b = np.array(pairs, dtype=float).T
    if len(lines) > 3 + n_terms:
        number, text = lines[3 + n_terms]
        raise ConfigError(f"{path}:{number}: {text!r}: expected the end of the file after N = {n_terms} pairs")
    return period, a0, a, b


def write_coefficient_file(path, period_s: float, a0_mmhg: float, a_mmhg, b_mmhg) -> Path:
    """Write the authors' format (%.16e, as their ``output_series_coeffs_to_txt``)."""
    path = Path(path)
    lines = [f"{len(a_mmhg)}", f"{period_s:.16e}", f"{a0_mmhg:.16e}"]
    lines += [f"{x:.16e}    {y:.16e}" for x, y in zip(a_mmhg, b_mmhg)]
    path.write_text("\n".join(lines) + "\n")
    return path


# -- the waveform ---------------------------------------------------------------------------------
@dataclass
class FourierWaveform:
    """p(t) = a0 + sum a_n cos(n w t') + b_n sin(n w t'), t' = t + phase_offset_s, w = 2 pi / period_s.

    Coefficients are stored in mmHg (as in the files); :meth:`pressure_dyn_cm2` gives CGS.
    """

    period_s: float
    a0_mmhg: float
    a_mmhg: np.ndarray
    b_mmhg: np.ndarray
    phase_offset_s: float = 0.0
    source: str = ""
    calibration_targets: tuple[str, ...] | None = None  # as the source file declares them

    table_points: int = 1 << 16

    def __post_init__(self):
        self.a_mmhg = np.asarray(self.a_mmhg, dtype=float)
        self.b_mmhg = np.asarray(self.b_mmhg, dtype=float)
        if not (self.period_s > 0.0) or self.a_mmhg.shape != self.b_mmhg.shape or self.a_mmhg.ndim != 1:
            raise ValueError("expected period_s > 0 and a, b of the same length")
        self._omega = 2.0 * np.pi / self.period_s
        self._n = np.arange(1, len(self.a_mmhg) + 1)
        # The evaluation table: the series at M equispaced times of one period, exactly (an inverse
        # real FFT of the coefficients), closed periodically; linear interpolation between entries.
        m = int(self.table_points)
        if m < 2 * self.n_terms + 2:
            raise ValueError(f"table_points = {m}: expected at least 2 N + 2 = {2 * self.n_terms + 2}")
        spectrum = np.zeros(m // 2 + 1, dtype=complex)
        spectrum[0] = self.a0_mmhg
        spectrum[1:self.n_terms + 1] = 0.5 * (self.a_mmhg - 1j * self.b_mmhg)
        table = np.fft.irfft(spectrum, n=m) * m * DYN_CM2_PER_MMHG
        self._table = np.append(table, table[0])
        self._table_list = self._table.tolist()
        self._per_period = m / self.period_s

    @property
    def n_terms(self) -> int:
        return len(self.a_mmhg)

    def pressure_dyn_cm2(self, t_s):
        """P_V at time(s) t (s), dyn/cm^2, from the table (a float for a float, else an array).

        The table error is at most h^2/8 max|p''| with h = period / table_points (see
        :meth:`table_error_bound_dyn_cm2`); a scalar call is far cheaper than the exact sum's
        (docs/performance.md).
        """
        if np.ndim(t_s) == 0:
            x = (float(t_s) + self.phase_offset_s) * self._per_period
            x -= math.floor(x / self.table_points) * self.table_points
            i = int(x)
            if i >= self.table_points:  # x rounded up to M
                i, x = self.table_points - 1, float(self.table_points)
            f = x - i
            tab = self._table_list
            return tab[i] + f * (tab[i + 1] - tab[i])
        x = np.mod((np.asarray(t_s, dtype=float) + self.phase_offset_s) * self._per_period, self.table_points)
        i = np.minimum(x.astype(np.int64), self.table_points - 1)
        f = x - i
        return self._table[i] + f * (self._table[i + 1] - self._table[i])

    __call__ = pressure_dyn_cm2

    def pressure_exact_dyn_cm2(self, t_s):
        """The sum term by term with cos/sin (no table), dyn/cm^2; its cost grows with N
        (docs/performance.md)."""
        theta = self._omega * (np.asarray(t_s, dtype=float)[..., None] + self.phase_offset_s) * self._n
        mmhg = self.a0_mmhg + np.sum(self.a_mmhg * np.cos(theta) + self.b_mmhg * np.sin(theta), axis=-1)
        value = mmhg * DYN_CM2_PER_MMHG
        return float(value) if np.ndim(value) == 0 else value

    def table_error_bound_dyn_cm2(self) -> float:
        """h^2/8 max|p''| with max|p''| <= sum (n w)^2 (|a_n| + |b_n|): the table's worst error."""
        h = self.period_s / self.table_points
        p2 = np.sum((self._n * self._omega) ** 2 * (np.abs(self.a_mmhg) + np.abs(self.b_mmhg)))
        return h * h / 8.0 * p2 * DYN_CM2_PER_MMHG

    def pressure_mmhg(self, t_s):
        value = self.pressure_dyn_cm2(t_s)
        return value / DYN_CM2_PER_MMHG

    def write(self, path) -> Path:
        """The coefficient file of this series (period = the simulated cycle)."""
        return write_coefficient_file(path, self.period_s, self.a0_mmhg, self.a_mmhg, self.b_mmhg)

    def stats_mmhg(self, samples: int = 4096) -> dict:
        """min / max / mean over one period (mmHg), sampled."""
        t = np.arange(samples) * self.period_s / samples
        p = self.pressure_mmhg(t)
        return dict(min=float(p.min()), max=float(p.max()), mean=float(p.mean()),
                    t_min_s=float(t[p.argmin()]), t_max_s=float(t[p.argmax()]))


def waveform_from_trace(t_s, p_mmhg, *, cycle_s: float = DEFAULT_CYCLE_S, source_period_s: float | None = None,
                        smoothing_radius_s: float = DEFAULT_RADIUS_S, n_terms: int = DEFAULT_TERMS,
                        phase_offset_s: float = 0.0, source: str = "") -> FourierWaveform:
    """Samples -> smoothed series. The samples' period is ``source_period_s`` (default: their span)."""
    path = Path(source or "<samples>")
    t, p, period = _one_period(path, np.asarray(t_s, float), np.asarray(p_mmhg, float), source_period_s)
    a0, a, b = piecewise_linear_fourier(t, p, period, n_terms)
    a, b = smooth_coefficients(a, b, period, smoothing_radius_s)
    return FourierWaveform(cycle_s, a0, a, b, phase_offset_s=phase_offset_s, source=source)


def load_waveform(path, *, cycle_s: float = DEFAULT_CYCLE_S, source_period_s: float | None = None,
                  smoothing_radius_s: float = DEFAULT_RADIUS_S, n_terms: int = DEFAULT_TERMS,
                  phase_offset_s: float = 0.0, file_format: str = "auto") -> FourierWaveform:
    """A CSV trace (smoothed, ``n_terms`` terms) or a coefficient file (as it is, truncated to
    ``n_terms`` if longer). ``file_format``: 'csv', 'coefficients' or 'auto' (by the suffix: .csv is a
    trace, anything else a coefficient file). Both are time-scaled to ``cycle_s``."""
    path = Path(path)
    most = (FourierWaveform.table_points - 2) // 2
    if n_terms > most:
        raise ConfigError(f"{path}: {n_terms} Fourier terms: expected at most {most} (the evaluation table of "
                          f"{FourierWaveform.table_points} points resolves 2 N + 2)")
    kind = file_format
    if kind == "auto":
        kind = "csv" if path.suffix.lower() == ".csv" else "coefficients"
    if kind == "csv":
        t, p = read_trace_csv(path)
        waveform = waveform_from_trace(t, p, cycle_s=cycle_s, source_period_s=source_period_s,
                                       smoothing_radius_s=smoothing_radius_s, n_terms=n_terms,
                                       phase_offset_s=phase_offset_s, source=str(path))
        waveform.calibration_targets = read_calibration_targets(path)
        return waveform
    if kind != "coefficients":
        raise ConfigError(f"{path}: format {file_format!r}: expected 'auto', 'csv' or 'coefficients'")
    period, a0, a, b = read_coefficient_file(path)
    if source_period_s is not None and not math.isclose(period, source_period_s, rel_tol=1e-9):
        raise ConfigError(f"{path}:2: period {period!r} s: expected the source_period_s {source_period_s!r} "
                          f"of the scene")
    return FourierWaveform(cycle_s, a0, a[:n_terms], b[:n_terms], phase_offset_s=phase_offset_s,
                           source=str(path))
