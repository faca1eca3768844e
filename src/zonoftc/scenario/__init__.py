"""Scenario schema (TOML), validation and the paper presets.

A scenario is the problem data of one closed-loop simulation: horizon and sampling, the
reference trajectory, the estimators (sensor pairs and zonotope reduction), the noise and
disturbance bounds, the safety stop, and the injected sensor faults. Schema::

    name = "paper_sim1"                 # required, non-empty string
    description = "..."                 # optional, default ""
    [simulation]
    duration = 20.0                     # required, s, > 0
    dt = 0.001                          # required, s, 0 < dt < duration
    seed = 0                            # required, int >= 0
    substeps = 4                        # optional, int >= 1 (plant RK4 substeps per dt)
    initial_state = "rest"              # optional: "rest" | "reference"
    plant = "model"                     # optional: "model" (eq. 3, zonoftc's RK4) | "mujoco"
    external_torque = [0.0, 30.0]       # optional, N m per joint on top of the drive (a push)
    external_torque_window = [1.0, 2.0] #   s, [t0, t1) of it
    [trajectory]
    kind = "sine"                       # required, only "sine"
    amplitude = [1.0, 1.0]              # required, rad (relative joint angles q1, q2)
    angular_frequency = [1.0, 1.0]      # required, rad/s
    phase = [0.0, 0.0]                  # optional, rad
    offset = [0.0, 0.0]                 # optional, rad
    [estimators]
    pairs = ["S1H-S2E", "S1E-S2E"]      # required, non-empty subset of sensors.PAIRS, no repeats
    reduction_order = 20                # optional, the paper's s, int >= 4
    reduction_method = "combastel"      # optional: combastel | girard | pca
    [noise]                             # optional table; defaults = [Seed] Sec. 4
    hall_bound = 0.011                  # rad, >= hall resolution
    encoder_bound = 3.2e-5              # rad, >= encoder resolution
    omega = "model"                     # "model" (derived, default) or 4 radii > 0 of Omega
    initial_radius = 0.01               # radius of the box X_i(0)
    [controller]                        # optional table
    torque_stop_limit = 0.0             # N m, >= 0; 0 = off
    torque_stop_on = "deviation"        # "deviation" |u_cmd - u_ref| (default) | "command" |u_cmd|
    switching = "hysteresis"            # "argmin" (eq. 20) | "hysteresis" | "dwell"
    hysteresis = 0.5                    # h in (0, 1): switch when a cost < (1 - h) x the current
    dwell = 0.05                        # s, T_d >= 0: least time on a pair (policy "dwell")
    blend = 0.02                        # s, >= 0: bumpless transfer after a switch; default 0
                                        # for argmin (eq. 21 as printed), 0.02 s otherwise
    [diagnosis]                         # optional table
    readmit = false                     # true: a sensor comes back after N_r passing samples
    detectors = ["residual", "horizon", "acceleration"]  # pair tests: eq. (19), the open-loop
                                        # horizon test, the acceleration test of the readings
    horizon = 40                        # samples between the horizon predictor's restarts
    [safety]                            # optional table: the fail-safe layer (zonoftc.supervision)
    enabled = true                      # false: the paper's scheme as printed
    speed_limit = [3.927, 3.927]        # rad/s, SLS; default 1.25 x the rated joint speeds
    position_tolerance = 0.02           # rad, SLP: bound of the brake's following error, kept
                                        # from the end stop with the braking distance
    reference_margin = 0.05             # rad, references stay this far inside the end stops
    startup = 0.5                       # s, start-up time from rest (default: from the sine)
    following_error = [0.1, 0.1]        # rad, following-error limit per joint
    following_error_after = 0.5         # s, the following-error monitor is armed from then on
    stop_deceleration = [12.566, 12.566]  # rad/s^2, category-1 brake; default the accel. limits
    hold_samples = 5                    # held-value isolation: samples a counter must hold
    [[faults]]                          # zero or more, at most one per sensor
    sensor = "S1E"
    kind = "outage"                     # outage | bias | drift | scale | noise | intermittent |
                                        # stuck | spike | dropout | hall_invalid
    time = 9.999                        # s, 0 <= time < duration (optional with windows / times)
    value = 0.0                         # required for bias / drift / scale / noise / stuck
    windows = [[1.0, 1.2], [2.0, 2.1]]  # intermittent / dropout: ordered, disjoint (start, end]
    period = 0.5                        # intermittent instead of windows: a window of duty x
    duty = 0.2                          #   period every period from time on
    times = [1.0, 2.5]                  # spike: increasing times inside the run
    size = 3                            # spike: miscount in counts (non-zero whole number)

Unknown keys are errors naming the full dotted key; wrong types name the field and the expected
type. Cross-field limits (trajectory against the CRS A465 limits over the simulated duration,
noise bounds against the sensor resolutions, fault times against the duration) are checked on
construction, so a :class:`Scenario` that exists is valid.

The package's modules: :mod:`~zonoftc.scenario.sections` (one dataclass per table, with its
defaults), :mod:`~zonoftc.scenario.schema` (:class:`Scenario`, and :data:`SECTIONS`, where a table
is registered), :mod:`~zonoftc.scenario.loader` (the TOML files) and
:mod:`~zonoftc.scenario.readers` (typed field readers). Everything public is importable from
``zonoftc.scenario``.
"""

from zonoftc.scenario.loader import dump_scenario, load_scenario
from zonoftc.scenario.schema import SECTIONS, Scenario, Section
from zonoftc.scenario.sections import (
    DEFAULT_BLEND,
    DEFAULT_DWELL,
    DEFAULT_FOLLOWING_ERROR,
    DEFAULT_FOLLOWING_ERROR_AFTER,
    DEFAULT_HOLD_SAMPLES,
    DEFAULT_HORIZON,
    DEFAULT_HYSTERESIS,
    DEFAULT_INITIAL_RADIUS,
    DEFAULT_OMEGA,
    DEFAULT_POSITION_TOLERANCE,
    DEFAULT_REDUCTION_ORDER,
    DEFAULT_REFERENCE_MARGIN,
    DEFAULT_SPEED_LIMIT_FACTOR,
    DEFAULT_SUBSTEPS,
    DEFAULT_SWITCHING,
    DETECTORS,
    INITIAL_STATES,
    MAX_HORIZON,
    MIN_REDUCTION_ORDER,
    OMEGA_MODEL,
    PAPER_OMEGA,
    PLANTS,
    REDUCTION_METHODS,
    SWITCHING_POLICIES,
    TORQUE_STOP_ON,
    ControllerConfig,
    DiagnosisConfig,
    EstimatorConfig,
    NoiseConfig,
    SafetyConfig,
    SimulationConfig,
)

__all__ = [
    "DEFAULT_BLEND",
    "DEFAULT_DWELL",
    "DEFAULT_FOLLOWING_ERROR",
    "DEFAULT_FOLLOWING_ERROR_AFTER",
    "DEFAULT_HOLD_SAMPLES",
    "DEFAULT_HORIZON",
    "DEFAULT_HYSTERESIS",
    "DEFAULT_INITIAL_RADIUS",
    "DEFAULT_OMEGA",
    "DEFAULT_POSITION_TOLERANCE",
    "DEFAULT_REDUCTION_ORDER",
    "DEFAULT_REFERENCE_MARGIN",
    "DEFAULT_SPEED_LIMIT_FACTOR",
    "DEFAULT_SUBSTEPS",
    "DEFAULT_SWITCHING",
    "DETECTORS",
    "INITIAL_STATES",
    "MAX_HORIZON",
    "MIN_REDUCTION_ORDER",
    "OMEGA_MODEL",
    "PAPER_OMEGA",
    "PLANTS",
    "REDUCTION_METHODS",
    "SECTIONS",
    "SWITCHING_POLICIES",
    "TORQUE_STOP_ON",
    "ControllerConfig",
    "DiagnosisConfig",
    "EstimatorConfig",
    "NoiseConfig",
    "SafetyConfig",
    "Scenario",
    "Section",
    "SimulationConfig",
    "dump_scenario",
    "load_scenario",
]
