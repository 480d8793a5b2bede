"""The one path from a robot's URDF to the file a simulator loads (PyBullet's :mod:`kinretarget.sim.model`,
MuJoCo's :mod:`kinretarget.mujoco_model`; a viewer builds on it too).

* :mod:`~kinretarget.urdf.document`: :class:`~kinretarget.urdf.document.UrdfDocument`, the URDF read with
  yourdfpy (after a strict, safe XML parse), edited in place, and written back with what yourdfpy does not
  model carried over from the file; the root link and the moving links.
* :mod:`~kinretarget.urdf.inertia`: the one rule for a link's mass properties and its repair.
* :mod:`~kinretarget.urdf.meshes`: mesh URIs resolved, meshes converted once to binary STL in a cache, the
  URDF pointed at them.

The submodules are imported by name: this package imports none of them, so reading a Collada header
(:func:`~kinretarget.urdf.meshes.collada_is_y_up`, used when a robot is loaded) loads neither yourdfpy
nor trimesh.
"""
