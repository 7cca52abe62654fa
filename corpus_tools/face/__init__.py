"""Marker motion mapped onto a face mesh (rule ``facemap_*``).

Read first: :mod:`.facemap`. ``mesh`` reads the template mesh and its placement,
``gltf`` writes the animated ``.glb`` clips, ``figure`` draws the assignment figure.
"""
