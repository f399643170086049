// Reads a camchain through the installed dualspec and projects a point: exit 0 when it works.
#include <iostream>

#include "estimation/io/camchain.h"
#include "estimation/models/camera/camera.h"

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  const dualspec::io::Camchain chain = dualspec::io::ReadCamchain(argv[1]);
  std::string error;
  const auto camera = dualspec::Camera::Create(chain.rig.cameras.at(0), &error);
  Eigen::Vector2d pixel;
  if (!camera || !camera->Project(Eigen::Vector3d(0.1, -0.05, 2.0), &pixel)) return 1;
  std::cout << "projected to " << pixel.transpose() << "\n";
  return 0;
}
