"""The robots deltactl knows by name: their published parameters, and the estimates filling gaps.

The industrial robot is built from the published data of an Autonox24 RL5-1450-6kg Delta
(the CIIRC test bed's parameter files, see the README); values the source does not publish
are estimates, marked in :data:`ESTIMATES`.  :meth:`deltactl.Params.industrial` builds it.
"""

__all__ = ["INDUSTRIAL", "ESTIMATES"]

#: The industrial preset's values that the source does not publish: our estimates and why.
ESTIMATES = {
    "rotor_inertia": "motor rotor 1.5e-4 kg m^2 (a 1 kW-class servo motor) added to the published "
                     "gearbox inertia 2.07e-4 kg m^2 at the motor",
    "coulomb_friction": "6 N m at the joint: about 0.1 N m at the motor through the 55:1 gearbox, "
                        "a few per cent of such a drive's rated torque",
    "damping": "2 N m s/rad at the joint (viscous losses of gearbox and bearings)",
    "torque_limit": "400 N m at the joint: a peak motor torque of about 8 N m x 55 x 0.9 efficiency",
    "encoder_counts": "2^20 counts per motor revolution (a 20-bit absolute encoder)",
    "control": "2 kHz control with one period of delay between measurement and torque",
    "noise": "one encoder count of angle noise (standard deviation) before quantisation",
}

#: The Autonox24 RL5-1450-6kg (3-DoF variant), from its published geometry, masses and drive.
#:
#: - Geometry: base radius 0.330 m (the circumscribed circle of the base triangle, taken as
#:   the shoulder radius), upper arm 0.420 m, forearm 1.055 m, platform radius 0.125 m.
#: - Upper arm: 3.696 kg with its centre of mass 0.2463 m out along the arm; deltactl's arm
#:   keeps its centre at L1/2, so ``m1`` is the gravity-equivalent mass 3.696 x 0.2463 / 0.21
#:   = 4.335 kg (the 0.027 m sideways offset of the centre, a 6 degree phase of the arm's
#:   gravity torque, is left out); ``I1`` = 0.208218 kg m^2 about the shoulder (the file's
#:   total before its parallel-axis subtractions).
#: - Forearm: two bars of 0.525 kg, each 0.043009 kg m^2 about its centre: ``m2`` = 1.05 kg,
#:   ``I2`` = 0.086018 kg m^2; platform 2.916 kg.
#: - Drive: gear ratio 55; rotor inertia, friction and torque limit are estimates
#:   (:data:`ESTIMATES`).
INDUSTRIAL = dict(L1=0.420, L2=1.055, R=0.330, r=0.125, m1=3.696 * 0.2463 / 0.21, m2=2 * 0.525,
                  mP=2.916, I1=0.208218, I2=2 * 0.043009, g=9.81, damping=2.0, gear_ratio=55.0,
                  rotor_inertia=2.07e-4 + 1.5e-4, coulomb_friction=6.0, coulomb_velocity=0.01, payload=0.0,
                  torque_limit=400.0)
