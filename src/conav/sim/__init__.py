"""The embedded simulator: everything that knows the true world. Its rooms, bottom to top:

- ``scene.py`` the one scene type (mesh, instances, rooms) that every other module of ``sim/`` builds on;
  ``debian_packages.py`` assets that come in Debian packages (``apt-get download``, ``dpkg-deb -x``);
- ``render/`` RGB-D + instance renderers (OpenGL, Embree), textures, glTF containers, the primitive
  mesh builder;
- ``houses/`` procedural house families: floor plans, room types, furniture models and their placement;
- ``scenes/`` scene specs (``procedural:7``, mesh paths), scan loaders (HM3D, meshes), export in HM3D layout;
- ``navigability.py`` the navigability grid and geodesic distances; ``motion.py`` actuation noise and
  localisation; ``noise.py`` / ``noise_kernels.py`` sensor noise; ``frame_chain.py`` a step's frames,
  each rendered while the team loop uses the one before;
- ``datasets/`` ObjectNav episodes: generation, Habitat dataset reading and writing, statistics;
- ``env.py`` N-robot stepping with collisions, on top of all of them.

``sim`` imports only ``core`` from the rest of conav. The flat module names of earlier releases
(``conav.sim.procedural``, ``conav.sim.render_gl``, ...) still import, with a DeprecationWarning, until the
next release (:mod:`conav.sim._moved`).
"""

from conav.sim import _moved

_moved.install()
