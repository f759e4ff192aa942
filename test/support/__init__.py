"""
Helpers of the tests, importable from every tier (``test/conftest.py`` puts ``test/`` first).

``ros``
    the environment of ROS processes, domain leases, starting and stopping processes (no ROS
    import: the unit tier imports it too);
``peer``
    the tests' own ROS peer, a publisher and a listener run as a script, and the messages it
    sends;
``bags``
    real CDR bytes from rclpy and a synthetic but physical tracking run written as a bag.
``loops``
    the closed loop of a controller bank with the paper's drives (no ROS);
``clock``
    a clock the test moves by hand, for the loop cores.
"""

from pathlib import Path

#: The repository (the working directory of every process the tests start).
ROOT = Path(__file__).resolve().parents[2]
