"""Prints the largest vertex displacement of every shape key of a GLB's mesh in Blender.

Run after scripts/blender_check_glb.py in the same Blender process (what
`mien_tests::blender_check` does), it measures the mesh that script imported:

    blender -b --factory-startup --python-exit-code 1 \
        --python scripts/blender_check_glb.py \
        --python tests/scripts/blender_shape_key_displacements.py -- FILE.glb EXPECTED.json

Run alone (`--python tests/scripts/blender_shape_key_displacements.py -- FILE.glb`), it
imports FILE.glb itself. For every shape key after the first ("Basis"), in order, one
line

    displacement: <index> <largest |key - relative key| over the vertices, metres> <name>

(index 0 = the first key after Basis, i.e. the GLB's first morph target; the name last,
as Blender spells it), then "displacement: keys <count>". Exits 1 when there is not
exactly one mesh object.
"""

import sys


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if not argv:
        print("displacement: usage: blender -b --python "
              "tests/scripts/blender_shape_key_displacements.py -- FILE.glb")
        return 2
    import numpy
    if "bool" not in vars(numpy):
        numpy.bool = bool  # Blender 3.4's glTF importer still uses it
    import bpy

    meshes = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    if not meshes:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.import_scene.gltf(filepath=argv[0])
        meshes = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    if len(meshes) != 1:
        print("displacement: FAIL: %d mesh objects, expected 1" % len(meshes))
        return 1
    me = meshes[0].data
    blocks = list(me.shape_keys.key_blocks) if me.shape_keys else []
    n = len(me.vertices)

    def coords(block):
        co = numpy.empty(3 * n, dtype=numpy.float64)
        block.data.foreach_get("co", co)
        return co.reshape(n, 3)

    for index, block in enumerate(blocks[1:]):
        reference = block.relative_key if block.relative_key is not None else blocks[0]
        delta = coords(block) - coords(reference)
        largest = float(numpy.sqrt((delta * delta).sum(axis=1)).max()) if n else 0.0
        print("displacement: %d %.9e %s" % (index, largest, block.name))
    print("displacement: keys %d" % max(len(blocks) - 1, 0))
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    if code:
        sys.exit(code)
