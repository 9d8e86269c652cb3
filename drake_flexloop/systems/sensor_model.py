"""SensorModel and IdealSensors: the rig's encoders and strain gauges (Section 6).

The paper's sensors (Section 6; docs/model.md section 5): an encoder on each of the six
joints, whose rates come from simple differencing, and three strain gauges
on each of links 4 and 5.

Strain convention
-----------------
A gauge at distance ``x_g`` from the root of link ``k`` reads

    eps_g = h v_k''(x_g) = h psi''(x_g) . q_ek,

with ``h = sensors.gauge_distance_from_neutral_axis``. The sign is +v'':
the gauge sits on the face of the link at -h along the link's transverse
axis (the side away from positive deflection), where bending that curves
the link towards +v stretches the surface. The other face reads -h v''
(the form quoted in :meth:`drake_flexloop.model.bases.ShapeBasis.curvatures`);
the estimator (:mod:`drake_flexloop.systems.mu_tip_estimator`) divides by
the same +h, so the choice only has to be the same in both places.

Strain channels are ordered as the three gauges of link 4 (in the order of
``sensors.gauge_positions_link4``) then the three of link 5.

Kernels
-------
One sample is written once, as kernels over plain arrays (:mod:`drake_flexloop.model.kernels`):
``_sensor_sample`` (encoder rounding ``_round_to_step``, the noise, the ADC ``_adc``), ``_rate_estimate``
(the differenced rate and its filter, docs/model.md section 18), ``_sensor_advance`` (the state's shift and
filters), composed as ``_sensor_update``; ``_sensor_start`` at the start time and ``_sensor_rates`` for the
rate outputs. The float system and the compiled loop call them compiled, the AutoDiffXd system their generic
forms; the two roundings are float-only and carry explicit generic forms (a constant shift of an AutoDiffXd).
:func:`sampled_sensor_maps` gives their linear part as matrices, for the sampled closed loop.

Randomness
----------
The strain noise of sample ``k`` (taken at ``t_k = k T``) is
``strain_noise_std * w_k`` with ``w_k`` six standard normal numbers drawn
from a counter-based generator (numpy's Philox with key ``seed`` and
counter ``k``), where ``seed`` is a numeric parameter held in the context.
So the noise is a pure function of the context (its seed and time): the
same seed gives bit-identical logs in any process, whatever else was built
before, and resetting or cloning a context needs no generator state.
Drake's ``RandomSource`` was not used because pydrake 1.58 does not bind
``set_fixed_seed``: its default-context seed comes from a process-wide
instance counter, so reproducing a run would need every caller to call
``SetRandomContext`` on the whole diagram, which also resets every other
system's state to its default.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (BasicVector_, Diagram, DiagramBuilder, LeafSystem_, NumericParameterIndex,
                                       ValueProducer)
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain, PassThrough
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.model.kernels import generic, kernel
from drake_flexloop.model.params import Sensors
from drake_flexloop.model.rig import Rig

__all__ = [
    "N_GAUGES",
    "gauge_strain_matrix",
    "rate_filter_coefficient",
    "sampled_sensor_maps",
    "SensorParameters",
    "SensorModel_",
    "SensorModel",
    "IdealSensors",
    "add_sensor_model",
    "add_ideal_sensors",
]

#: Strain channels: three gauges on link 4, then three on link 5.
N_GAUGES = 6

# Philox counter word that carries the sample index. Philox increments the
# lowest word as it draws, so putting k in word 1 keeps the streams of
# different samples disjoint (a draw of 6 normals uses a few words of word 0).
_SAMPLE_COUNTER_WORD = 1
# Seeds are held in a double-valued numeric parameter: integers below 2^53
# are exact there.
_MAX_SEED = 2**53


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < _MAX_SEED:
        raise ValueError(f"seed = {seed!r} is out of range; valid: an integer in [0, 2^53)")
    return int(seed)


def gauge_strain_matrix(rig: Rig, sensors: Sensors | None = None) -> np.ndarray:
    """The matrix S (6, 4N) with gauge strains eps = S q_e (eps = h v''(x_g)).

    Rows: gauges of link 4 then link 5; columns: q_e in link order B1, B2,
    B4, B5. Row g of link k holds ``h psi''(x_g)`` in that link's N columns.

    Parameters
    ----------
    rig : Rig
    sensors : Sensors, optional
        Gauge positions (m from each link's root) and ``h`` (m); default
        ``rig.params.sensors``.
    """
    sensors = rig.params.sensors if sensors is None else sensors
    N = rig.N
    h = float(sensors.gauge_distance_from_neutral_axis)
    S = np.zeros((N_GAUGES, 4 * N))
    for row, slot, positions in ((0, 2, sensors.gauge_positions_link4), (3, 3, sensors.gauge_positions_link5)):
        S[row:row + 3, slot * N:(slot + 1) * N] = h * rig.bases[slot].curvatures(np.asarray(positions, dtype=float))
    return S


def _is_float(T) -> bool:
    return T is float


def rate_filter_coefficient(cutoff_hz, period_s: float) -> float | None:
    """a = exp(-2 pi f T) of the sampled first-order low-pass r_k = a r_{k-1} + (1 - a) d_k on a differenced
    rate (docs/model.md section 18), cutoff f in Hz, sample period T in s; None for no filter (cutoff None)."""
    return None if cutoff_hz is None else math.exp(-2.0 * math.pi * float(cutoff_hz) * float(period_s))


# ---------------------------------------------------------------- the kernels of one sample
#
# One sample of the sensors is written once, here: the float SensorModel and the compiled loop call these
# kernels compiled, the AutoDiffXd SensorModel calls their generic forms (model.kernels.generic), and the
# linear sampled loop (analysis.closed_loop) takes its sensor matrices from their derivatives
# (sampled_sensor_maps). The rounding of the encoders and of the ADC are float-only operations: kernels of
# their own with an explicit generic form.


def _round_to_step_generic(v, step):
    """:func:`_round_to_step` on any scalar type: a float is rounded; an AutoDiffXd is shifted by the constant
    ``round(v / step) step - v`` of its value, so its derivatives pass through unchanged."""
    if isinstance(v, (float, int, np.floating)):
        return np.rint(v / step) * step
    x = v.value()
    return v + (np.rint(x / step) * step - x)


@kernel(generic=_round_to_step_generic)
def _round_to_step(v, step):
    """``round(v / step) step``, v rounded to the nearest multiple of ``step`` (half to even): an encoder's
    reading of the angle v, rad, with ``step = delta = 2 pi / counts`` (Section 6; docs/model.md section 5)."""
    return np.rint(v / step) * step


def _adc_generic(e, step, full):
    """:func:`_adc` on any scalar type: a float as the kernel; an AutoDiffXd within the range is shifted by a
    constant (derivatives pass through), one beyond it is the clipped reading as a constant (derivative 0)."""
    if isinstance(e, (float, int, np.floating)):
        return np.rint(min(max(e, -full), full) / step) * step
    x = e.value()
    q = np.rint(min(max(x, -full), full) / step) * step
    if abs(x) > full:
        return type(e)(float(q))
    return e + (q - x)


@kernel(generic=_adc_generic)
def _adc(e, step, full):
    """The strain ADC's reading of ``e``: clipped to ``[-full, full]`` and rounded to ``step = 2 full / 2^bits``
    (docs/model.md section 17)."""
    return np.rint(min(max(e, -full), full) / step) * step


@kernel
def _sensor_sample(theta, strain, w, std, delta, adc_step, adc_full, p):
    """The samples p (12) = [encoder readings, strain readings] of the true angles ``theta`` (6, rad) and the
    gauges' strains ``strain`` (6): ``round(theta / delta) delta``, and ``strain + std w`` (w (6) standard
    normal, the noise when ``std > 0``) through the ADC when ``adc_step > 0`` (Section 6; docs/model.md
    sections 5, 17). Writes ``p[0:12]``."""
    for i in range(6):
        p[i] = _round_to_step(theta[i], delta)
        e = strain[i]
        if std > 0.0:
            e = e + std * w[i]
        if adc_step > 0.0:
            e = _adc(e, adc_step, adc_full)
        p[6 + i] = e


@kernel
def _rate_estimate(a, r, p, p_prev, period):
    """The rate estimate of a channel after its sample ``p`` = p_k (previous ``p_prev``, period T s): the
    differenced rate ``(p_k - p_{k-1}) / T``, low-passed when ``a >= 0`` as the sampled first-order filter
    ``r_k = a r_{k-1} + (1 - a) (p_k - p_{k-1}) / T`` with ``r = r_{k-1}`` (docs/model.md section 18)."""
    if a >= 0.0:
        return a * r + (1.0 - a) * (p - p_prev) / period
    return (p - p_prev) / period


@kernel
def _sensor_advance(x, n_p, rate_a, srate_a, i_rate, i_srate, period, out):
    """The sensors' state after a sample: ``out[:n_p]`` holds the new samples p_k on entry; writes the previous
    ones ``out[n_p:2 n_p] = x[:n_p]`` and the filtered rates (:func:`_rate_estimate`) of channels 0:6 at
    ``out[i_rate:i_rate + 6]`` when ``rate_a >= 0`` and of channels 6:12 at ``out[i_srate:i_srate + 6]``
    when ``srate_a >= 0``. ``x``: the state before, the same layout (docs/model.md section 18). The affine
    part of a sample, linear in (x, p_k)."""
    for i in range(n_p):
        out[n_p + i] = x[i]
    if rate_a >= 0.0:
        for i in range(6):
            out[i_rate + i] = _rate_estimate(rate_a, x[i_rate + i], out[i], x[i], period)
    if srate_a >= 0.0:
        for i in range(6):
            out[i_srate + i] = _rate_estimate(srate_a, x[i_srate + i], out[6 + i], x[6 + i], period)


@kernel
def _sensor_update(x, theta, strain, w, std, delta, adc_step, adc_full, rate_a, srate_a, i_rate, i_srate,
                   period, out):
    """One periodic sample of SensorModel into ``out``, its discrete state after the sample, from the state
    ``x`` before it: the samples of :func:`_sensor_sample`, then :func:`_sensor_advance` (``rate_a``,
    ``srate_a`` -1 for a filter that is off)."""
    _sensor_sample(theta, strain, w, std, delta, adc_step, adc_full, out)
    _sensor_advance(x, 2 * N_GAUGES, rate_a, srate_a, i_rate, i_srate, period, out)


@kernel
def _sensor_start(theta, strain, w, std, delta, adc_step, adc_full, out):
    """SensorModel's state at the start time into ``out``: sample 0 (:func:`_sensor_sample`) as both the current
    and the previous sample, so the differenced rates start at zero, and the filtered rates at zero."""
    _sensor_sample(theta, strain, w, std, delta, adc_step, adc_full, out)
    for i in range(2 * N_GAUGES):
        out[2 * N_GAUGES + i] = out[i]
    for i in range(4 * N_GAUGES, out.shape[0]):
        out[i] = 0.0


@kernel
def _sensor_rates(x, n_p, rate_a, srate_a, i_rate, i_srate, period, c0, out):
    """The rate readings of channels ``c0 .. c0 + len(out) - 1`` held in the sensors' state ``x`` (layout of
    :func:`_sensor_advance`) into ``out``: the filtered rate when that channel's filter is on, else the
    differenced rate of the state's last two samples (:func:`_rate_estimate`), 1/s of the channel's unit."""
    for j in range(out.shape[0]):
        i = c0 + j
        if i < 6 and rate_a >= 0.0:
            out[j] = x[i_rate + i]
        elif 6 <= i < 12 and srate_a >= 0.0:
            out[j] = x[i_srate + i - 6]
        else:
            out[j] = _rate_estimate(-1.0, 0.0, x[i], x[n_p + i], period)


def _gradient(values, n: int) -> np.ndarray:
    """The derivatives (len(values), n) of AutoDiffXd values (an empty derivative vector is zero)."""
    out = np.zeros((len(values), n))
    for i, v in enumerate(values):
        d = v.derivatives()
        out[i, :len(d)] = d
    return out


def sampled_sensor_maps(n_channels: int, period: float, encoder_rate_a: float | None = None,
                        strain_rate_a: float | None = None):
    """(A_s, B_s, C_s): one sample of the sensors without quantisation, noise and ADC, as linear maps.

    The sensors' state ``s = [p_k, p_{k-1}, r_k, s_k]`` (``p`` the ``n_channels`` samples; ``r`` (6) the
    filtered rates of channels 0:6 when ``encoder_rate_a`` is given, ``s`` (6) those of channels 6:12 when
    ``strain_rate_a`` is, docs/model.md section 18) advances at a sample as ``s_k = A_s s_{k-1} + B_s p_k``,
    and its readings ``[p; rates] = C_s s`` (rates in 1/s of each channel's unit; period T in s). The
    matrices are the derivatives of the generic forms of the kernels SensorModel runs (:func:`_sensor_advance`,
    :func:`_sensor_rates`) on AutoDiffXd: the maps are linear, so the derivatives are exact. ``a``: the
    filters' coefficients, :func:`rate_filter_coefficient`.
    """
    n_p = int(n_channels)
    a = -1.0 if encoder_rate_a is None else float(encoder_rate_a)
    b = -1.0 if strain_rate_a is None else float(strain_rate_a)
    if b >= 0.0 and n_p < 2 * N_GAUGES:
        raise ValueError(f"n_channels = {n_p} is out of range with the strain-rate filter; valid: >= 12")
    i_rate = 2 * n_p
    i_srate = i_rate + (6 if a >= 0.0 else 0)
    ns = i_srate + (6 if b >= 0.0 else 0)
    n = ns + n_p
    z = np.array([AutoDiffXd(0.0, np.eye(n)[i]) for i in range(n)], dtype=object)
    x = z[:ns]
    out = np.full(ns, 0.0, dtype=object)
    out[:n_p] = z[ns:]
    generic(_sensor_advance)(x, n_p, a, b, i_rate, i_srate, float(period), out)
    G = _gradient(out, n)
    rates = np.full(n_p, 0.0, dtype=object)
    generic(_sensor_rates)(x, n_p, a, b, i_rate, i_srate, float(period), 0, rates)
    C = np.vstack([np.eye(n_p, ns), _gradient(rates, n)[:, :ns]])
    return G[:, :ns], G[:, ns:], C


class SensorParameters(NamedTuple):
    """The numbers SensorModel's kernels run with (:attr:`SensorModel_.parameters`).

    The first nine fields are the arguments of :func:`_sensor_update` after the inputs, in its order
    (:attr:`kernel_args`).
    """

    std: float  #: strain noise per sample (0 with the noise off)
    delta: float  #: encoder step 2 pi / counts, rad
    adc_step: float  #: the ADC's step 2 range / 2^bits (0: no ADC)
    adc_full: float  #: the ADC's range (0: no ADC)
    rate_a: float  #: encoder rate filter's a = exp(-2 pi f_r T) (-1: off)
    srate_a: float  #: strain-rate filter's b = exp(-2 pi f_s T) (-1: off)
    i_rate: int  #: first discrete-state index of the filtered encoder rates (24)
    i_srate: int  #: first index of the filtered strain rates (24, or 30 after the encoder filter's)
    period: float  #: sample period T, s
    n_state: int  #: size of the discrete state (24, 30 or 36)
    S: np.ndarray  #: strain matrix (6, 4N), eps = S q_e (read-only)
    strain_input: bool  #: True: the input is ``strain`` (6), not ``q_e``
    seed: int  #: default seed of the strain noise

    @property
    def kernel_args(self) -> tuple:
        """(std, delta, adc_step, adc_full, rate_a, srate_a, i_rate, i_srate, period): :func:`_sensor_update`'s."""
        return tuple(self[:9])


class _NoiseSource:
    """The float SensorModel's Philox generator, held in a cache entry keyed on the seed parameter.

    Each sample resets its counter to the sample's (module docstring, "Randomness"): the draw is a
    function of (seed, k) alone, the same numbers a fresh ``Philox(key=seed, counter=...)`` gives,
    without building a generator per sample (30 us).
    """

    def __init__(self, seed: int = 0):
        self.bits = np.random.Philox(key=seed)
        self.key = self.bits.state["state"]["key"].copy()
        self.generator = np.random.Generator(self.bits)

    def standard_normal(self, k: int) -> np.ndarray:
        counter = np.zeros(4, dtype=np.uint64)
        counter[_SAMPLE_COUNTER_WORD] = k % 2**64
        self.bits.state = {"bit_generator": "Philox", "state": {"counter": counter, "key": self.key},
                           "buffer": np.zeros(4, dtype=np.uint64), "buffer_pos": 4, "has_uint32": 0, "uinteger": 0}
        return self.generator.standard_normal(N_GAUGES)

    def __deepcopy__(self, memo):
        out = _NoiseSource.__new__(_NoiseSource)
        out.bits = np.random.Philox(key=0)
        out.key = self.key.copy()
        out.generator = np.random.Generator(out.bits)
        return out


@TemplateSystem.define("SensorModel_", T_list=[float, AutoDiffXd])
def SensorModel_(T):
    """Sampled, quantised and noisy encoders and strain gauges (Section 6)."""

    class Impl(LeafSystem_[T]):
        """Encoders and strain gauges sampled every ``sample_period`` with hold.

        Inputs ``theta`` (6, rad, the true joint angles) and ``q_e`` (4N, the
        elastic coordinates, link order B1, B2, B4, B5). Outputs, held
        between samples:

        * ``theta`` (6, rad): encoder readings ``round(theta / delta) delta``
          with ``delta = 2 pi / encoder_counts_per_rev`` (round half to even);
        * ``theta_dot`` (6, rad/s): ``(theta_k - theta_{k-1}) / T``;
        * ``strain`` (6): ``S q_e + strain_noise_std w_k`` (S of
          :func:`gauge_strain_matrix`, w_k standard normal, see the module
          docstring; no noise with ``noise=False``);
        * ``strain_rate`` (6, 1/s): ``(strain_k - strain_{k-1}) / T``.

        Signal conditioning (docs/model.md sections 17-18), each off when its
        field of ``sensors`` is null:

        * ``adc_bits``, ``adc_range``: the strain ADC. A sample (noise
          included) is clipped to ``[-adc_range, adc_range]`` and rounded to
          the step ``2 adc_range / 2^adc_bits``.
        * ``encoder_rate_filter_cutoff`` f_r (Hz): the rate estimate is
          low-passed after differencing, ``r_k = a r_{k-1} + (1 - a) d_k``
          with ``d_k = (theta_k - theta_{k-1}) / T`` and ``a = exp(-2 pi f_r T)``
          (the sampled first-order lag: its step response at the samples is
          ``1 - exp(-2 pi f_r k T)``); six more discrete states, zero at t_0.
        * ``strain_rate_filter_cutoff`` f_s (Hz): the same low-pass on the
          differenced strains, ``s_k = b s_{k-1} + (1 - b) (strain_k -
          strain_{k-1}) / T``, ``b = exp(-2 pi f_s T)``: the estimator's
          strain rates (the tip rates of the mu-tip's rate, eq. 8) without
          the differenced noise; six more discrete states, after the
          encoder filter's, zero at t_0.
        * With ``strain_input=True`` the system reads an input ``strain`` (6,
          for example the amplifier's output, :class:`~drake_flexloop.systems.gauge_filter.GaugeFilter`)
          instead of ``q_e``.

        Sampling: an initialization event takes sample 0 at the start time
        t_0 and stores it as both the current and the previous sample, so
        the rates are zero until the first periodic sample at t_0 + T (the
        periodic update has offset T, period T: samples at k T). Without an
        initialization (a bare context) the samples are zero. Discrete state
        ``[theta_k, strain_k, theta_{k-1}, strain_{k-1}]`` (24). Numeric
        parameter ``seed`` (1), default from the constructor; see
        :meth:`set_seed`.

        AutoDiffXd: quantisation shifts each angle by a constant
        (``k delta - theta``), so gradients pass through unchanged, and the
        noise is a constant added to the value; the ADC shifts a strain
        within its range by a constant and makes one beyond it a constant
        (derivative zero); the seed parameter's derivatives are ignored.
        Both scalar types run the same kernels (module docstring).

        Parameters
        ----------
        rig : Rig
            Geometry and shape functions (N = ``rig.N`` modes per link).
        sensors : Sensors, optional
            Default ``rig.params.sensors``.
        noise : bool
            False keeps quantisation and sampling and drops the strain noise.
        seed : int
            Default seed of the strain noise, an integer in [0, 2^53).
        """

        def _construct(self, rig: Rig, sensors: Sensors | None = None, noise: bool = True, seed: int = 0,
                       strain_input: bool = False, converter=None):
            LeafSystem_[T].__init__(self, converter)
            sensors = rig.params.sensors if sensors is None else sensors
            counts = sensors.encoder_counts_per_rev
            if isinstance(counts, bool) or not isinstance(counts, (int, np.integer)) or counts <= 0:
                raise ValueError(f"sensors.encoder_counts_per_rev = {counts!r} is out of range; valid: an integer > 0")
            period = float(sensors.sample_period)
            if not (math.isfinite(period) and period > 0.0):
                raise ValueError(f"sensors.sample_period = {sensors.sample_period!r} is out of range; valid: (0, inf)")
            std = float(sensors.strain_noise_std)
            if not (math.isfinite(std) and std >= 0.0):
                raise ValueError(f"sensors.strain_noise_std = {std!r} is out of range; valid: [0, inf)")
            self._rig = rig
            self._sensors = sensors
            self._noise = bool(noise)
            self._default_seed = _check_seed(seed)
            self._delta = 2.0 * math.pi / int(counts)
            self._period = period
            self._std = std if self._noise else 0.0
            self._S = gauge_strain_matrix(rig, sensors)
            self._float = _is_float(T)
            self._strain_input = bool(strain_input)
            bits, full_scale = getattr(sensors, "adc_bits", None), getattr(sensors, "adc_range", None)
            self._adc = None if bits is None else (2.0 * float(full_scale) / 2.0 ** int(bits), float(full_scale))
            self._rate_a = rate_filter_coefficient(getattr(sensors, "encoder_rate_filter_cutoff", None), period)
            self._srate_a = rate_filter_coefficient(getattr(sensors, "strain_rate_filter_cutoff", None), period)
            # discrete state: samples (12), previous samples (12), then the filtered encoder rates (6)
            # and the filtered strain rates (6) when those filters are on
            self._i_rate = 4 * N_GAUGES
            self._i_srate = self._i_rate + (0 if self._rate_a is None else 6)

            self._theta_port = self.DeclareVectorInputPort("theta", 6)
            if self._strain_input:
                self._q_e_port = self.DeclareVectorInputPort("strain", N_GAUGES)
            else:
                self._q_e_port = self.DeclareVectorInputPort("q_e", rig.n_e)
            self.DeclareDiscreteState(self._i_srate + (0 if self._srate_a is None else 6))
            self._seed_index = self.DeclareNumericParameter(BasicVector_[T]([float(self._default_seed)]))
            if self._float:
                self._noise_cache = self.DeclareCacheEntry(
                    "strain-noise generator",
                    ValueProducer(allocate=lambda: AbstractValue.Make(_NoiseSource()), calc=self._CalcNoiseSource),
                    prerequisites_of_calc={self.numeric_parameter_ticket(NumericParameterIndex(self._seed_index))},
                )
            n_state = self._i_srate + (0 if self._srate_a is None else 6)
            S = self._S.copy()
            S.flags.writeable = False
            self._parameters = SensorParameters(
                self._std, self._delta, 0.0 if self._adc is None else self._adc[0],
                0.0 if self._adc is None else self._adc[1], -1.0 if self._rate_a is None else self._rate_a,
                -1.0 if self._srate_a is None else self._srate_a, self._i_rate, self._i_srate, self._period, n_state,
                S, self._strain_input, self._default_seed)
            self._kernel_args = self._parameters.kernel_args
            # the rate readings' arguments of _sensor_rates: 12 channels, the filters, their indices, T
            self._rate_args = (2 * N_GAUGES,) + self._kernel_args[4:9]
            self._zero_noise = np.zeros(N_GAUGES)
            # one sample, the start and the rate readings: the kernels compiled (float) or their generic forms
            k = (lambda f: f) if self._float else generic
            self._update_kernel, self._start_kernel, self._rates_kernel = (
                k(_sensor_update), k(_sensor_start), k(_sensor_rates))
            self._scratch = (lambda n: np.empty(n)) if self._float else (lambda n: np.full(n, 0.0, dtype=object))
            self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
            self.DeclarePeriodicDiscreteUpdateEvent(period, period, self._update)
            xd = {self.xd_ticket()}
            self.DeclareVectorOutputPort("theta", 6, self.CalcTheta, prerequisites_of_calc=xd)
            self.DeclareVectorOutputPort("theta_dot", 6, self.CalcThetaDot, prerequisites_of_calc=xd)
            self.DeclareVectorOutputPort("strain", N_GAUGES, self.CalcStrain, prerequisites_of_calc=xd)
            self.DeclareVectorOutputPort("strain_rate", N_GAUGES, self.CalcStrainRate, prerequisites_of_calc=xd)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other._rig, other._sensors, noise=other._noise, seed=other._default_seed,
                strain_input=other._strain_input, converter=converter
            )

        # -- properties -----------------------------------------------------

        @property
        def quantisation_step(self) -> float:
            """Encoder resolution delta = 2 pi / counts per revolution, rad."""
            return self._delta

        @property
        def sample_period(self) -> float:
            """Sample period T, s."""
            return self._period

        @property
        def noise_std(self) -> float:
            """Standard deviation of the strain noise per sample (0 if noise is off)."""
            return self._std

        @property
        def strain_matrix(self) -> np.ndarray:
            """S (6, 4N): noise-free strains S q_e (a copy)."""
            return self._S.copy()

        @property
        def parameters(self) -> SensorParameters:
            """The numbers the sensors' kernels run with (:class:`SensorParameters`, read-only)."""
            return self._parameters

        def set_seed(self, context, seed: int) -> None:
            """Set the strain-noise seed held in ``context`` (an integer in [0, 2^53))."""
            seed = _check_seed(seed)
            context.get_mutable_numeric_parameter(self._seed_index).SetAtIndex(0, T(float(seed)))

        def get_seed(self, context) -> int:
            """The strain-noise seed held in ``context``."""
            value = context.get_numeric_parameter(self._seed_index).GetAtIndex(0)
            return int(value if self._float else value.value())

        # -- sampling -------------------------------------------------------

        def _CalcNoiseSource(self, context, value):
            value.set_value(_NoiseSource(self.get_seed(context)))

        def _standard_normal(self, context) -> np.ndarray:
            """w_k (6,): standard normals of the sample at the context's time."""
            k = round(float(context.get_time() if self._float else context.get_time().value()) / self._period)
            if self._float:
                return self._noise_cache.Eval(context).standard_normal(k)
            counter = [0, 0, 0, 0]
            counter[_SAMPLE_COUNTER_WORD] = k % 2**64
            bits = np.random.Philox(key=self.get_seed(context), counter=counter)
            return np.random.Generator(bits).standard_normal(N_GAUGES)

        def _kernel_inputs(self, context):
            """(theta, strain, w): the true angles, the gauges' strains and the noise w_k of this sample."""
            q_e = self._q_e_port.Eval(context)
            strain = q_e if self._strain_input else self._S @ q_e
            w = self._standard_normal(context) if self._std > 0.0 else self._zero_noise
            return self._theta_port.Eval(context), strain, w

        def _initialize(self, context, discrete_state):
            out = self._scratch(discrete_state.get_vector().size())
            self._start_kernel(*self._kernel_inputs(context), *self._kernel_args[:4], out)
            discrete_state.set_value(out)

        def _update(self, context, discrete_state):
            x = context.get_discrete_state_vector().value()
            out = self._scratch(x.shape[0])
            self._update_kernel(x, *self._kernel_inputs(context), *self._kernel_args, out)
            discrete_state.set_value(out)

        # -- outputs --------------------------------------------------------

        def _rates(self, context, c0):
            out = self._scratch(6)
            self._rates_kernel(context.get_discrete_state_vector().value(), *self._rate_args, c0, out)
            return out

        def CalcTheta(self, context, output):
            output.SetFromVector(context.get_discrete_state_vector().value()[0:6])

        def CalcThetaDot(self, context, output):
            output.SetFromVector(self._rates(context, 0))

        def CalcStrain(self, context, output):
            output.SetFromVector(context.get_discrete_state_vector().value()[6:12])

        def CalcStrainRate(self, context, output):
            output.SetFromVector(self._rates(context, 6))

    return Impl


SensorModel = SensorModel_[None]


class IdealSensors(Diagram):
    """Exact sensors: the outputs of :class:`SensorModel` without its imperfections (no state).

    Inputs ``theta`` (6, rad), ``theta_dot`` (6, rad/s), ``q_e`` (4N) and
    ``q_e_dot`` (4N). Outputs, the same names as :class:`SensorModel`'s:
    ``theta`` and ``theta_dot`` passed through, ``strain = S q_e`` and
    ``strain_rate = S q_e_dot`` (6 each; S of :func:`gauge_strain_matrix`).
    No quantisation, noise or sampling: the sensor option for linearisation
    and for checking what the imperfections cost. Each output depends only
    on its own input (direct feedthrough).

    Built of Drake's compiled ``PassThrough`` and ``MatrixGain``: with ideal
    sensors these run at every integrator stage, and a Python system there
    costs about 10 us per evaluation. Converts to AutoDiffXd (``ToAutoDiffXd``)
    like any diagram of Drake's primitives.
    """

    def __init__(self, rig: Rig, sensors: Sensors | None = None):
        Diagram.__init__(self)
        sensors = rig.params.sensors if sensors is None else sensors
        self._S = gauge_strain_matrix(rig, sensors)
        b = DiagramBuilder()
        for name, system in (("theta", PassThrough(6)), ("theta_dot", PassThrough(6))):
            system = b.AddNamedSystem(f"{name}_pass", system)
            b.ExportInput(system.get_input_port(), name)
            b.ExportOutput(system.get_output_port(), name)
        for src, name in (("q_e", "strain"), ("q_e_dot", "strain_rate")):
            if self._S.shape[1]:
                gain = b.AddNamedSystem(f"{name}_gain", MatrixGain(self._S))
                b.ExportInput(gain.get_input_port(), src)
                b.ExportOutput(gain.get_output_port(), name)
            else:  # a rigid rig: the inputs have size 0 and the strains are zero
                b.ExportInput(b.AddNamedSystem(f"no_{src}", PassThrough(0)).get_input_port(), src)
                b.ExportOutput(b.AddNamedSystem(f"{name}_zero", ConstantVectorSource(np.zeros(N_GAUGES)))
                               .get_output_port(), name)
        b.BuildInto(self)

    @property
    def strain_matrix(self) -> np.ndarray:
        """S (6, 4N): strains S q_e (a copy)."""
        return self._S.copy()


def add_sensor_model(
    builder: DiagramBuilder,
    rig: Rig,
    sensors: Sensors | None = None,
    *,
    seed: int = 0,
    noise: bool = True,
    strain_input: bool = False,
    name: str = "sensors",
) -> SensorModel:
    """Add a :class:`SensorModel` (float) to ``builder``; its ports are left unconnected.

    The seed becomes the default of the system's ``seed`` parameter, so every
    context of the built diagram starts with it (no ``SetRandomContext``
    needed). Connect the plant's ``theta`` and ``q_e`` to the inputs.

    Parameters
    ----------
    builder : DiagramBuilder
    rig : Rig
    sensors : Sensors, optional
        Default ``rig.params.sensors``.
    seed : int
        Strain-noise seed, an integer in [0, 2^53).
    noise : bool
        False: quantisation and sampling only (``--no-noise``).
    name : str
        System name in the diagram.
    """
    system = builder.AddSystem(SensorModel(rig, sensors, noise=noise, seed=seed, strain_input=strain_input))
    system.set_name(name)
    return system


def add_ideal_sensors(
    builder: DiagramBuilder, rig: Rig, sensors: Sensors | None = None, *, name: str = "sensors"
) -> IdealSensors:
    """Add :class:`IdealSensors` (float) to ``builder`` (``sensors: ideal``); ports unconnected."""
    system = builder.AddSystem(IdealSensors(rig, sensors))
    system.set_name(name)
    return system
