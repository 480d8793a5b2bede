"""The ``kinretarget`` command.

- ``kinretarget robots``: the arm table of every bundled robot;
- ``kinretarget ik ROBOT SIDE X Y Z``: one wrist target through the elbow-circle IK;
- ``kinretarget retarget INPUT --robot NAME``: a motion-capture file to a joint trajectory, a report and
  a plot of the hand paths (``--simulate``: then executed in PyBullet);
- ``kinretarget simulate TRAJECTORY.npz``: a trajectory executed in PyBullet, with its report and plot;
- ``kinretarget demo``: what ``make demo`` runs (the bundled CMU clip, retargeted and executed);
- ``kinretarget learn INPUT... --robot NAME --repertoire FILE``: demonstrations retargeted and memorised as
  exemplars of gestures (003 §5.4; ``--name``, ``--performer``);
- ``kinretarget recognize INPUT --repertoire FILE``: a demonstration compared with the memorised
  gestures: confidences and verdict (003 §5.3), ``--online`` as it unfolds, ``--plot`` over time;
- ``kinretarget sequences learn|recognize TRAJECTORY... --model FILE``: movement sequences learnt from joint
  trajectories without labels (000: primitives, specializers, HMMs), or recognised (``--online``);
- ``kinretarget benchmark recognition [--robot NAME]``: the recognizer on the Bandai-Namco gestures
  across styles (P1, P2, P3, novelty; issue 15);
- ``kinretarget language build INPUT... --robot cog --out FILE``: a gestural language (004) learnt from
  motion files;
- ``kinretarget mimic INPUT [--language FILE]``: a 2-D hand path answered by the primitive that mimics it
  best (``--sequence``: a sequence of primitives, one per piece of the path; ``--simulate``: executed in
  PyBullet).
- ``kinretarget actions demo|learn``: parametric actions (001): the robot pushes a box in PyBullet, the
  pushes are learnt and a requested push made; or recorded pushes (npz, CSV, C3D) learnt;
- ``kinretarget mpma train|play``: paired inverse/forward models (002) trained on the YMCA, then danced
  in PyBullet;
- ``kinretarget view INPUT``: the demonstrator beside the robot in a browser (viser);
- ``kinretarget retarget-batch DIR_OR_MANIFEST --robot NAME --out DIR``: a corpus retargeted on Dask.

Errors are one line (``--debug`` shows the traceback).
"""

from kinretarget.cli.command import build_parser, main
from kinretarget.cli.common import arm_table, robot_from_arg

__all__ = ["arm_table", "build_parser", "main", "robot_from_arg"]
