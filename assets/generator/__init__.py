"""The procedural object generator behind ``python -m assets.generate_objects``.

``solids`` holds the manifold3d modelling helpers and the collision decomposition, ``uv`` the
texture-coordinate projections and the OBJ writer, ``textures`` the label and skin painters,
``models`` the parametric shape builders (one per kind of object) and ``variants`` the catalog
table that instantiates them.
"""
