"""The names and defaults the command line shows in its help, below every heavy import: the
registered scenarios' names and the defaults of ``pmarm run`` and ``pmarm reproduce``
(re-exported where they are used: :mod:`pmarm.experiment.named`, :mod:`pmarm.pipeline.plan`).
``pmarm --help`` reads them without importing numpy, numba, scipy or xarray.
"""

__all__ = ["REGISTERED", "CONTROLLERS", "OUT", "REPRODUCE_RECORD", "BASE_FRAME", "BASE_FRAME_DEFINITION"]

#: the registered scenarios: name -> the constructor of
#: :class:`~pmarm.experiment.named.NamedScenarios` that makes it (``Scenario.<constructor>()``;
#: :data:`~pmarm.experiment.scenario.SCENARIOS` holds them)
REGISTERED = {"paper": "paper", "paper_1khz": "paper_1khz", "paper_tuned": "paper_tuned",
              "contact": "contact_demo", "contact_analytic": "contact_analytic",
              "realistic": "realistic"}
#: the controllers of ``pmarm run`` and ``pmarm reproduce`` without ``--controllers``
CONTROLLERS = ("ilbc", "iilsmc", "pd", "ilbc_practical")
#: the output folder without ``--out``
OUT = "results"
#: what ``pmarm reproduce`` keeps of each trial's time series without ``--record``: the last
#: trial's, which the figures draw (the tables count every trial's figures of merit)
REPRODUCE_RECORD = "last"

#: the frame of every position and pose of the arm pmarm reads and gives (fk, ik, the
#: pictures of the arm): B_0 of :mod:`pmarm.kinematics.arm`, PMA 1 at beta = 0
#: (:mod:`pmarm.kinematics.pcc`)
BASE_FRAME = "arm base frame B0"
BASE_FRAME_DEFINITION = ("origin at the centre of section 1's base plate, z along the unbent "
                         "arm, x towards PMA 1")
