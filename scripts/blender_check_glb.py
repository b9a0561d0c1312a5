"""Imports a GLB into Blender headless and checks it against an expectation.

    blender -b --factory-startup --python-exit-code 1 \
        --python scripts/blender_check_glb.py -- FILE.glb EXPECTED.json

EXPECTED.json (every key optional except target_names):
    {
      "vertex_count": 9409,                 # vertices of the imported mesh
      "target_names": ["jawOpen", ...],     # morph targets, in order
      "dimensions_m": [0.16, 0.22, 0.09],   # glTF-frame (x, y, z) size in metres
      "dimensions_tolerance_m": 1e-4,
      "normal_map": true,                   # the material has an image-fed Normal Map node
      "animated_targets": 3                 # shape keys driven by the imported action
    }

Blender's glTF importer names shape keys from mesh.extras.targetNames, after a first
"Basis" key; a name is cut to 63 UTF-8 bytes and gets ".001", ".002"... when it is
taken ("Basis" itself is reserved). The check expects exactly that.

Prints a report (one "check:" line per item, then "RESULT: PASS" or "RESULT: FAIL")
and exits 1 on any mismatch or error. Tested with Debian's Blender 3.4, whose importer
still uses numpy.bool (gone from NumPy >= 1.24): the alias is restored first.
"""

import json
import sys


def blender_name(desired, used):
    """The name Blender's importer gives a shape key (find_unused_name)."""
    stem, suffix, counter = desired[:63], "", 1
    while True:
        name = stem + suffix
        if len(name.encode("utf-8")) > 63:
            stem = stem[:-1]
            continue
        if name not in used:
            return name
        suffix = ".%03d" % counter
        counter += 1


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if len(argv) != 2:
        print("usage: blender -b --factory-startup --python-exit-code 1 "
              "--python scripts/blender_check_glb.py -- FILE.glb EXPECTED.json")
        return 2
    glb_path, expected_path = argv
    with open(expected_path, encoding="utf-8") as f:
        expected = json.load(f)

    try:
        import numpy
    except ImportError:
        print("blender_check_glb: Blender's Python has no numpy, which its glTF importer "
              "needs: install it (Debian: apt-get install python3-numpy, which "
              "scripts/setup.sh --dev does)")
        print("RESULT: FAIL (numpy missing)")
        return 1
    if "bool" not in vars(numpy):
        numpy.bool = bool  # Blender 3.4's glTF importer still uses it
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.import_scene.gltf(filepath=glb_path)
    failures = []

    def check(name, ok, detail):
        print("check: %-18s %s  %s" % (name, "ok  " if ok else "FAIL", detail))
        if not ok:
            failures.append(name)

    print("blender_check_glb: Blender %s, file %s" % (bpy.app.version_string, glb_path))
    check("import", "FINISHED" in result, "operator result %s" % sorted(result))
    meshes = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    check("mesh objects", len(meshes) == 1, "%d: %s" % (len(meshes), [o.name for o in meshes]))
    if len(meshes) != 1:
        print("RESULT: FAIL (%s)" % ", ".join(failures))
        return 1
    ob = meshes[0]
    me = ob.data

    if "vertex_count" in expected:
        check("vertex count", len(me.vertices) == expected["vertex_count"],
              "%d (expected %d), %d faces" % (len(me.vertices), expected["vertex_count"], len(me.polygons)))

    keys = [k.name for k in me.shape_keys.key_blocks] if me.shape_keys else []
    used = {"Basis"}
    want = ["Basis"] if expected["target_names"] else []
    for name in expected["target_names"]:
        got = blender_name(name, used)
        used.add(got)
        want.append(got)
    check("shape key count", len(keys) == len(want), "%d (expected %d incl. Basis)" % (len(keys), len(want)))
    check("shape key names", keys == want,
          "first %s" % keys[:4] if keys == want else "got %s, expected %s" % (keys, want))

    if "dimensions_m" in expected:
        # The basis mesh's own vertices: ob.dimensions would include the shape keys that
        # the imported animation drives at the current frame. The importer turns glTF's
        # +y up into Blender's +z up, (x, y, z) -> (x, -z, y), so glTF's size is (x, z, y).
        cos = [v.co for v in me.vertices]
        size = [max(c[i] for c in cos) - min(c[i] for c in cos) for i in range(3)]
        gltf_dims = [size[0], size[2], size[1]]
        tol = expected.get("dimensions_tolerance_m", 1e-4)
        ok = all(abs(a - b) <= tol for a, b in zip(gltf_dims, expected["dimensions_m"]))
        check("dimensions (m)", ok, "%s (expected %s)" % (
            ["%.5f" % v for v in gltf_dims], ["%.5f" % v for v in expected["dimensions_m"]]))

    if "normal_map" in expected:
        found = False
        for slot in ob.material_slots:
            mat = slot.material
            if mat and mat.use_nodes:
                for node in mat.node_tree.nodes:
                    if node.type == "NORMAL_MAP" and node.inputs["Color"].is_linked:
                        found = found or node.inputs["Color"].links[0].from_node.type == "TEX_IMAGE"
        check("normal map", found == expected["normal_map"], "image-fed Normal Map node: %s" % found)

    if "animated_targets" in expected:
        sk = me.shape_keys
        action = sk.animation_data.action if sk and sk.animation_data else None
        curves = len(action.fcurves) if action else 0
        check("animation", curves == expected["animated_targets"],
              "action %s with %d shape-key curves (expected %d)" % (
                  action.name if action else None, curves, expected["animated_targets"]))

    if failures:
        print("RESULT: FAIL (%s)" % ", ".join(failures))
        return 1
    print("RESULT: PASS")
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    if code:
        sys.exit(code)
