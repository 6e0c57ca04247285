# Several mesh files; each parallel world flies one of them (swarmkit/worlds/mesh_bank.py).
name: mesh_bank
paths: []                 # mesh files or globs (.obj .stl .ply .glb .gltf .off); required
tracks: {}                # with track: own, {<file stem>: {waypoints: [...], starts: [...]}}
track: random             # random: a random track per world and episode; own: each map's in `tracks`
seed: 0                   # -, unused: maps are drawn from the layout seeds (seed % number of maps)
scale: 1.0                # -, factor on the files' coordinates
up_axis: z                # the files' up axis: z, or y for glTF-style files
padding: 1.0              # m, free space around the meshes' bounding box in the bounds
floor_z: null             # m, height of the floor; null: the lowest mesh bottom
esdf_spacing: 0.1         # m, ESDF grid spacing (one grid covers every map)
exact_band: 3             # cells, width of the exact-distance band on each side of the surface
waypoint_radius: 1.5      # m, tolerance of waypoints that give none
max_bytes: 2000000000     # bytes, the most the bank's ESDF grids may take together
