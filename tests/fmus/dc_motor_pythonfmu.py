"""A DC motor FMU in the style other tools export, built with pythonfmu (FMI 2.0 CS).

Unlike ``models/dc_motor``, the initial state is set through the parameters
``theta0``/``omega0``; the outputs ``theta``/``omega`` have
``initial="calculated"`` and cannot be started; the input is ``voltage``; and
there is an optional Coulomb friction torque ``tau_c`` (N·m). Physics: the
two-state motor of the paper (J, b, K, R as in ``lqrl.dc_motor_problem()``):

    dtheta/dt = omega
    domega/dt = -(b/J + K^2/(R J)) omega + K/(R J) voltage - tau_c sign(omega) / J

Each step integrates these equations exactly with the voltage and the friction
torque held at their values at the start of the step (zero-order hold): the
matrix exponential of the augmented system, from scipy. With ``tau_c = 0`` the
step is the zero-order-hold discretisation that python-control computes.

Build with ``pythonfmu build -f dc_motor_pythonfmu.py`` (the tests do it through
``pythonfmu.builder.FmuBuilder``).
"""

import math

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from scipy.linalg import expm

#: (step, J, b, K, R) -> (Phi, Gamma) of the zero-order hold.
_DISCRETISATIONS: dict = {}


class dc_motor_py(Fmi2Slave):  # the class name is the FMU's model name
    """Voltage in; angle and velocity out; initial state through parameters."""

    author = "lqrl tests"
    description = "DC motor (Busoniu et al., AQTR 2010), initial state through parameters"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.voltage = 0.0
        self.theta = 0.0
        self.omega = 0.0
        self.theta0 = 0.0
        self.omega0 = 0.0
        self.J = 3.24e-5
        self.b = 3.0e-6
        self.K = 53.6e-3
        self.R = 9.50
        self.tau_c = 0.0
        self.register_variable(Real("voltage", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous,
                                    description="Armature voltage (V)"))
        for name, what in (("theta", "Shaft angle (rad)"),
                           ("omega", "Angular velocity (rad/s)")):
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.calculated, description=what))
        for name, what in (("theta0", "Initial angle (rad)"),
                           ("omega0", "Initial velocity (rad/s)"),
                           ("J", "Rotor inertia (kg m2)"), ("b", "Viscous friction (N m s/rad)"),
                           ("K", "Torque constant (N m/A)"), ("R", "Armature resistance (Ohm)"),
                           ("tau_c", "Coulomb friction torque (N m)")):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, description=what))

    def exit_initialization_mode(self):
        """The initial state comes from the parameters."""
        self.theta, self.omega = float(self.theta0), float(self.omega0)

    def _discretise(self, h):
        key = (h, self.J, self.b, self.K, self.R)
        if key not in _DISCRETISATIONS:  # fmi2Reset makes a new instance: cache per process
            a = np.array([[0.0, 1.0], [0.0, -(self.b / self.J + self.K ** 2 / (self.R * self.J))]])
            bm = np.array([[0.0, 0.0], [self.K / (self.R * self.J), -1.0 / self.J]])
            aug = np.zeros((4, 4))
            aug[:2, :2], aug[:2, 2:] = a * h, bm * h
            e = expm(aug)
            _DISCRETISATIONS[key] = (e[:2, :2], e[:2, 2:])
        return _DISCRETISATIONS[key]

    def do_step(self, current_time, step_size):
        """One step of the exact zero-order-hold solution."""
        phi, gam = self._discretise(step_size)
        friction = self.tau_c * (math.copysign(1.0, self.omega) if self.omega != 0.0 else 0.0)
        x = phi @ np.array([self.theta, self.omega]) + gam @ np.array([self.voltage, friction])
        self.theta, self.omega = float(x[0]), float(x[1])
        return True
