"""Study stage: paired flight studies in the simulator and the calibration of the vehicle-aware challenge.

The stage takes plain data (scene configs composed by the task layer, a
:class:`~windplan.challenge.spec.ChallengeSpec`) and writes plain files; ``bench/flight_study.py``
and the task layer (:mod:`windplan.tasks.study`) drive it.

* :mod:`~windplan.study.scenes`: study scenes with their CFD wind, and the named scene sets;
* :mod:`~windplan.study.missions`: reproducible random missions;
* :mod:`~windplan.study.plans`: the compared plans and one mission flown with all of them;
* :mod:`~windplan.study.journal`: the resumable record (``study.json``, ``missions.jsonl``);
* :mod:`~windplan.study.runner`: the study itself, on worker processes;
* :mod:`~windplan.study.statistics`: paired statistics with bootstrap intervals;
* :mod:`~windplan.study.report`: the Markdown tables and the figure;
* :mod:`~windplan.study.calibration`: the coefficient grid and the rule that picks the calibration.
"""

from windplan.study.calibration import GRID, MAX_TIME_RATIO, calibrate, choose, coefficient_grid, score_candidate
from windplan.study.errors import StudyError
from windplan.study.journal import STUDY_FORMAT, read_records
from windplan.study.missions import draw_missions, mission_jobs
from windplan.study.plans import LABELS, PLANS, SceneCosts
from windplan.study.report import markdown, plot_study
from windplan.study.runner import run_study
from windplan.study.scenes import SCENE_SETS, SceneConfig, StudyRequest, StudyScene, flow_path, load_scene
from windplan.study.statistics import TIE_M, bootstrap_mean_ci, paired_rows, scene_groups, summarise_study

__all__ = [
    "GRID",
    "LABELS",
    "MAX_TIME_RATIO",
    "PLANS",
    "SCENE_SETS",
    "STUDY_FORMAT",
    "TIE_M",
    "SceneConfig",
    "SceneCosts",
    "StudyError",
    "StudyRequest",
    "StudyScene",
    "bootstrap_mean_ci",
    "calibrate",
    "choose",
    "coefficient_grid",
    "draw_missions",
    "flow_path",
    "load_scene",
    "markdown",
    "mission_jobs",
    "paired_rows",
    "plot_study",
    "read_records",
    "run_study",
    "scene_groups",
    "score_candidate",
    "summarise_study",
]
