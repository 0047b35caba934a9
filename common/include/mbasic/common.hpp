#pragma once
// common/: the vocabulary every module speaks. Start here.
#include "mbasic/common/camera.hpp"          // PinholeCamera: project / back-project
#include "mbasic/common/command_line.hpp"    // the flags every tool shares (CLI11)
#include "mbasic/common/face_model.hpp"      // FaceModel: the Waters forward model, expressions
#include "mbasic/common/feature_points.hpp"  // the 22 (+ chin) points, FeaturePointSet, JSON form
#include "mbasic/common/geometry.hpp"        // Vec2/Vec3/Mat3, rotations, RigidTransform
#include "mbasic/common/head_model.hpp"      // HeadModel: mesh + annotation import
#include "mbasic/common/json_file.hpp"       // read_json_file
#include "mbasic/common/params.hpp"          // the 20 synthesis parameters, HeadPose
#include "mbasic/common/result.hpp"          // Result<T>, Error, ErrorCode
#include "mbasic/common/version.hpp"         // kVersion
