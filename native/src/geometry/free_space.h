// Free-space evidence (session 9; docs/labelling.md "Session 9"): segments of space that the photos
// show to be empty, the common currency of the proxy-carving work. Two sources produce them:
//  - sun rays (geometry/proxy_carve): a surface point the photos see confidently lit has nothing
//    opaque between it and the sun, so the segment from it towards the sun is empty;
//  - camera rays (geometry/silhouette_evidence): a pixel whose colour is that of the surface behind a
//    proxy blob, not the blob's, sees through the blob, so the segment from the camera to that
//    surface is empty.
// A consumer (the carving) accumulates the segments, weighted, and removes the proxy's material where
// enough of them agree. A segment never includes its endpoints' own surface: `to` stops short of it.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace sunshift {

struct FreeSegment {
  Eigen::Vector3d from = Eigen::Vector3d::Zero();  // world frame, metres
  Eigen::Vector3d to = Eigen::Vector3d::Zero();
  float weight = 1.0f;  // confidence in [0, 1]; 0 carries no evidence
  int view = -1;        // the view whose pixel gave it, -1 if none
};

using FreeSegments = std::vector<FreeSegment>;

}  // namespace sunshift
