"""
The numbers of the paper (Mandić, Šekara, Lazarević), in one place.

See docs/design.md for which of the printed numbers follow from which parameters.
"""

#: Motor gain K of eq. (4) [rad/(V s)]: three identical Maxon DC motors.
K = 22.515
#: Motor time constant T of eq. (4) [s].
T = 0.0056409
#: Gear ratios N of joints 1..3.
GEAR_RATIOS: tuple[float, float, float] = (185.0, 632.0, 140.0)
#: The tuning the paper chooses, λ = 10 T.
LAMBDA_FACTOR = 10.0
#: ω0² of eq. (9) [rad²/s²] (a period of about 4.85 s).
OMEGA0_SQUARED = 1.677
#: The lag pole printed in eq. (10), ``3.2 / T`` for λ = 10 T [rad/s].
PRINTED_LAG_POLE = 586.1162704
#: Ellipse of section 2.1: semi-axes [m] and tip speed [m/s].
ELLIPSE_SEMI_AXES = (0.2, 0.1)
ELLIPSE_SPEED = 0.2
#: Table 1, maximum tip error [mm]: loop 1, and loops 2, 3, 4, 5 ...
TABLE1_MM = (0.5408, 0.013606)
