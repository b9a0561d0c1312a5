"""Plays a sequence GLB in Blender and measures every frame against the expected meshes.

    blender -b --factory-startup --python-exit-code 1 \
        --python crates/mien-register/tests/scripts/blender_sequence_frames.py -- \
        FILE.glb EXPECTED.f32 FPS

EXPECTED.f32: little-endian float32, F x n x 3, the per-frame vertex positions in glTF
axes (+y up), metres. Imports FILE.glb, sets the scene to the time t / FPS of each frame t
(the importer keys glTF seconds at scene frames time x scene fps), evaluates the mesh with
its shape keys and object animation in world space, turns Blender's +z up back into glTF
axes, and prints one line per frame

    frame: <t> <largest distance to the expected positions, metres>

then "frame: count <F>". Exits 1 when there is not exactly one mesh object.
"""

import sys


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if len(argv) != 3:
        print("frame: usage: ... -- FILE.glb EXPECTED.f32 FPS")
        return 2
    glb, expected_path, fps = argv[0], argv[1], float(argv[2])
    import numpy
    if "bool" not in vars(numpy):
        numpy.bool = bool  # Blender 3.4's glTF importer still uses it
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=glb)
    meshes = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    if len(meshes) != 1:
        print("frame: FAIL: %d mesh objects" % len(meshes))
        return 1
    ob = meshes[0]
    n = len(ob.data.vertices)
    expected = numpy.fromfile(expected_path, dtype="<f4").reshape(-1, n, 3)
    scene = bpy.context.scene
    scene_fps = scene.render.fps / scene.render.fps_base
    for t in range(expected.shape[0]):
        frame = t / fps * scene_fps
        scene.frame_set(int(numpy.floor(frame)), subframe=float(frame - numpy.floor(frame)))
        depsgraph = bpy.context.evaluated_depsgraph_get()
        evaluated = ob.evaluated_get(depsgraph)
        me = evaluated.to_mesh()
        co = numpy.empty(3 * n, dtype=numpy.float64)
        me.vertices.foreach_get("co", co)
        co = co.reshape(n, 3)
        m = numpy.array(evaluated.matrix_world)
        world = co @ m[:3, :3].T + m[:3, 3]
        gltf = numpy.stack([world[:, 0], world[:, 2], -world[:, 1]], axis=1)
        err = numpy.sqrt(((gltf - expected[t]) ** 2).sum(axis=1)).max()
        print("frame: %d %.9e" % (t, err))
        evaluated.to_mesh_clear()
    print("frame: count %d" % expected.shape[0])
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    if code:
        sys.exit(code)
