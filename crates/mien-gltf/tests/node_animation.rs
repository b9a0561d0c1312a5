//! The node pose and its animation: rest pose on the node (mm → m), translation and
//! rotation channels in the weight animation's clip, quaternions kept in one hemisphere,
//! default morph weights, and the refusals of bad poses.

use glam::{Quat, Vec3};
use mien_gltf::{
    GltfError, GltfExport, GltfOptions, MorphTarget, NodeAnimation, NodePose, WeightAnimation,
    export_glb, validate,
};
use mien_mesh::TriangleMesh;

fn triangle() -> TriangleMesh {
    TriangleMesh {
        positions: vec![
            Vec3::ZERO,
            Vec3::new(10.0, 0.0, 0.0),
            Vec3::new(0.0, 10.0, 0.0),
        ],
        triangles: vec![[0, 1, 2]],
        ..Default::default()
    }
}

fn pose(angle: f32, x_mm: f32) -> NodePose {
    NodePose {
        rotation: Quat::from_rotation_y(angle),
        translation_mm: Vec3::new(x_mm, 0.0, 500.0),
    }
}

#[test]
fn node_pose_and_animation_round_trip() {
    let mesh = triangle();
    let mut export = GltfExport::new("seq", &mesh);
    let mut moved = mesh.positions.clone();
    moved[2].z += 1.0;
    export.morph_targets.push(MorphTarget {
        name: "dct_01".into(),
        positions: moved,
    });
    export.default_weights = Some(vec![0.25]);
    export.animation = Some(WeightAnimation {
        name: "seq".into(),
        times_s: vec![0.0, 0.5, 1.0],
        weights: vec![vec![0.25], vec![1.0], vec![0.0]],
    });
    export.node_pose = Some(pose(0.1, 20.0));
    // The third key is the same rotation written from the other hemisphere.
    let flipped = NodePose {
        rotation: -Quat::from_rotation_y(0.3),
        ..pose(0.3, 40.0)
    };
    export.node_animation = Some(NodeAnimation {
        name: "seq".into(),
        times_s: vec![0.0, 0.5, 1.0],
        poses: vec![pose(0.1, 20.0), pose(0.2, 30.0), flipped],
    });
    let glb = export_glb(&export, &GltfOptions::default()).unwrap();
    let (doc, buffers, _) = gltf::import_slice(&glb).unwrap();
    let node = doc.nodes().next().unwrap();
    let (t, r, s) = node.transform().decomposed();
    assert!((Vec3::from(t) - Vec3::new(0.02, 0.0, 0.5)).length() < 1e-6);
    assert!(Quat::from_array(r).angle_between(Quat::from_rotation_y(0.1)) < 1e-5);
    assert_eq!(s, [1.0, 1.0, 1.0]);
    assert_eq!(node.mesh().unwrap().weights(), Some(&[0.25][..]));
    assert_eq!(doc.animations().count(), 1);
    let anim = doc.animations().next().unwrap();
    assert_eq!(anim.channels().count(), 3);
    for channel in anim.channels() {
        let reader = channel.reader(|b| Some(&buffers[b.index()]));
        match reader.read_outputs().unwrap() {
            gltf::animation::util::ReadOutputs::Translations(tr) => {
                let tr: Vec<[f32; 3]> = tr.collect();
                assert!((tr[2][0] - 0.04).abs() < 1e-7 && (tr[2][2] - 0.5).abs() < 1e-7);
            }
            gltf::animation::util::ReadOutputs::Rotations(ro) => {
                let q: Vec<Quat> = ro.into_f32().map(Quat::from_array).collect();
                assert!(q[1].dot(q[2]) > 0.0, "keys in one hemisphere");
                assert!(q[2].angle_between(Quat::from_rotation_y(0.3)) < 1e-5);
            }
            gltf::animation::util::ReadOutputs::MorphTargetWeights(w) => {
                assert_eq!(w.into_f32().collect::<Vec<_>>(), vec![0.25, 1.0, 0.0]);
            }
            _ => panic!("unexpected channel"),
        }
    }
}

#[test]
fn a_pose_animation_alone_is_a_clip_of_its_own() {
    let mesh = triangle();
    let mut export = GltfExport::new("head", &mesh);
    export.node_animation = Some(NodeAnimation {
        name: "head".into(),
        times_s: vec![0.0, 1.0],
        poses: vec![pose(0.0, 0.0), pose(0.5, 10.0)],
    });
    let glb = export_glb(&export, &GltfOptions::default()).unwrap();
    let (doc, _, _) = gltf::import_slice(&glb).unwrap();
    let anim = doc.animations().next().unwrap();
    assert_eq!(anim.name(), Some("head"));
    assert_eq!(anim.channels().count(), 2);
}

#[test]
fn bad_poses_and_default_weights_are_refused() {
    let mesh = triangle();
    let options = GltfOptions::default();
    let mut export = GltfExport::new("x", &mesh);
    export.node_pose = Some(NodePose {
        rotation: Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
        translation_mm: Vec3::ZERO,
    });
    assert!(matches!(
        validate(&export, &options),
        Err(GltfError::Animation { .. })
    ));
    export.node_pose = Some(NodePose {
        rotation: Quat::IDENTITY,
        translation_mm: Vec3::new(f32::NAN, 0.0, 0.0),
    });
    assert!(matches!(
        validate(&export, &options),
        Err(GltfError::NonFinite { .. })
    ));
    export.node_pose = None;
    export.node_animation = Some(NodeAnimation {
        name: "a".into(),
        times_s: vec![0.0, 0.0],
        poses: vec![pose(0.0, 0.0), pose(0.1, 0.0)],
    });
    assert!(matches!(
        validate(&export, &options),
        Err(GltfError::Animation { .. })
    ));
    export.node_animation = None;
    export.default_weights = Some(vec![1.0]);
    assert!(matches!(
        validate(&export, &options),
        Err(GltfError::Animation { .. })
    ));
}
