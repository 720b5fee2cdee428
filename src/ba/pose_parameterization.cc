#include "ba/pose_parameterization.h"

#include <ceres/manifold.h>
#include <ceres/sphere_manifold.h>
#include <ceres/problem.h>

namespace pavemap {

void AddPoseParameterBlocks(ceres::Problem* problem, Rigid3d* cam_from_world) {
  double* rotation = Rotation(cam_from_world);
  if (!problem->HasParameterBlock(rotation)) {
    // The manifold keeps the quaternion on the unit sphere; start it there.
    cam_from_world->rotation.normalize();
    problem->AddParameterBlock(rotation, 4, new ceres::EigenQuaternionManifold);
  }
  problem->AddParameterBlock(Translation(cam_from_world), 3);
}

void SetPoseConstant(ceres::Problem* problem, Rigid3d* cam_from_world) {
  AddPoseParameterBlocks(problem, cam_from_world);
  problem->SetParameterBlockConstant(Rotation(cam_from_world));
  problem->SetParameterBlockConstant(Translation(cam_from_world));
}

void AddPoseParameterBlocks(ceres::Problem* problem, RotationAndCentre* pose) {
  double* rotation = Rotation(pose);
  if (!problem->HasParameterBlock(rotation)) {
    pose->cam_from_world_rotation.normalize();
    problem->AddParameterBlock(rotation, 4, new ceres::EigenQuaternionManifold);
  }
  problem->AddParameterBlock(Centre(pose), 3);
}

void SetPoseConstant(ceres::Problem* problem, RotationAndCentre* pose) {
  AddPoseParameterBlocks(problem, pose);
  problem->SetParameterBlockConstant(Rotation(pose));
  problem->SetParameterBlockConstant(Centre(pose));
}

void AddUnitVectorParameterBlock(ceres::Problem* problem, Eigen::Vector3d* unit_vector) {
  if (problem->HasParameterBlock(unit_vector->data())) return;
  unit_vector->normalize();
  problem->AddParameterBlock(unit_vector->data(), 3, new ceres::SphereManifold<3>);
}

}  // namespace pavemap
