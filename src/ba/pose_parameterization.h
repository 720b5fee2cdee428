#pragma once

// The one pose layout used with Ceres everywhere in pavemap (see cost_functions.h): a pose
// cam_from_world is two parameter blocks that live inside a Rigid3d, so an optimiser works on
// the map's own storage and nothing has to be copied back:
//   Rotation(&pose)    → 4 doubles [x y z w] on ceres::EigenQuaternionManifold
//   Translation(&pose) → 3 doubles on Euclidean space
// The global ground normal n_w is a 3-vector on ceres::SphereManifold<3>.

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/rigid3d.h"

namespace ceres {
class Problem;
}  // namespace ceres

namespace pavemap {

inline double* Rotation(Rigid3d* cam_from_world) { return cam_from_world->rotation.coeffs().data(); }
inline double* Translation(Rigid3d* cam_from_world) { return cam_from_world->translation.data(); }

// Adds both blocks of the pose with their manifolds (the problem owns the manifolds, as with
// ceres::Problem's default options). Re-adding a pose already in the problem is harmless.
void AddPoseParameterBlocks(ceres::Problem* problem, Rigid3d* cam_from_world);
// Holds both blocks of a pose constant (the gauge keyframe, keyframes outside a window).
void SetPoseConstant(ceres::Problem* problem, Rigid3d* cam_from_world);
// The camera-centre layout of a pose, for ReprojectionFromCentreCost: the same rotation block
// and the camera centre in the world instead of the translation. A copy, not the map's
// storage (the normal test solves on copies).
struct RotationAndCentre {
  explicit RotationAndCentre(const Rigid3d& cam_from_world)
      : cam_from_world_rotation(cam_from_world.rotation),
        centre_in_world(-(cam_from_world.rotation.conjugate() * cam_from_world.translation)) {}
  Eigen::Quaterniond cam_from_world_rotation;
  Eigen::Vector3d centre_in_world;
};
inline double* Rotation(RotationAndCentre* pose) {
  return pose->cam_from_world_rotation.coeffs().data();
}
inline double* Centre(RotationAndCentre* pose) { return pose->centre_in_world.data(); }
void AddPoseParameterBlocks(ceres::Problem* problem, RotationAndCentre* pose);
void SetPoseConstant(ceres::Problem* problem, RotationAndCentre* pose);

// Adds n_w on the unit sphere; it is normalised first, as the manifold requires.
void AddUnitVectorParameterBlock(ceres::Problem* problem, Eigen::Vector3d* unit_vector);

}  // namespace pavemap
