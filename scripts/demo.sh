#!/usr/bin/env bash
# The demo: installs what is missing, builds the dualspec tool, and runs the main jobs on
# generated data. Results go to ./out/demo (or the folder given as the first argument).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$root/out/demo}"
bash "$root/scripts/build.sh" --target dualspec
tool="$root/build/apps/dualspec"
step() { printf '\n== %s\n' "$*"; }

# Start clean, but only ever delete a folder an earlier demo made.
if [ -e "$out" ]; then
  if [ -f "$out/.dualspec-demo" ]; then rm -rf "$out"; else
    echo "demo: $out exists and was not made by the demo; give another folder" >&2; exit 1
  fi
fi
mkdir -p "$out" && touch "$out/.dualspec-demo"

step "1. Check the bundled rig description (camchain, board, sensors)"
"$tool" validate --camchain "$root/data/demo/camchain.yaml" --board "$root/data/demo/board.yaml"

step "2. Render a calibration image set (40 pairs: 640x480 visible, 160x120 thermal, 9x6 board) with ground truth"
"$tool" simulate-calib --out "$out/calib_set" --seed 1 --sim_pairs 40

step "3. Calibrate both cameras and T_C1_C0 from the images (detection, one Ceres problem, sigmas, report)"
"$tool" calibrate --images "$out/calib_set" --out "$out/calib" --thermal_polarity normal
"$tool" validate --camchain "$out/calib/camchain.yaml"

step "4. Hand-eye: render the same rig on a robot flange (20 poses, robot noise 0.02 deg / 0.1 mm) and solve T_E_C0, T_E_C1, T_B_K with step 3's camchain (its uncertainty enters the sigmas)"
"$tool" simulate-handeye --out "$out/handeye_set" --seed 1
"$tool" handeye --set "$out/handeye_set" --camchain "$out/calib/camchain.yaml" --out "$out/handeye"

step "5. Simulate a TRON-like rendezvous (nominal scenario, seed 1): IMU 200 Hz, visible and thermal VO 1 Hz"
"$tool" simulate --scenario nominal --seed 1 --out "$out/nominal"
"$tool" validate --dataset "$out/nominal"

step "6. Real-time mode: error-state EKF (IMU as control input, both VO streams), and the thesis' filter beside it"
"$tool" estimate --dataset "$out/nominal" --mode ekf --static_init auto --out "$out/nominal_ekf"
"$tool" estimate --dataset "$out/nominal" --mode ekf --variant thesis --out "$out/nominal_ekf_thesis"

step "7. Post-flight mode: sliding-window and batch Ceres smoothers, then the comparison report (EKF vs window vs batch)"
"$tool" estimate --dataset "$out/nominal" --mode window --out "$out/nominal_window"
# The batch smoother also estimates the thermal camera's T_I_C1 and time offset (simulated: 0 ms).
"$tool" estimate --dataset "$out/nominal" --mode batch --out "$out/nominal_batch" \
  --estimate_extrinsic cam1 --estimate_time_offset cam1
"$tool" compare --dataset "$out/nominal" --out "$out/nominal_compare"

step "8. A blinded spectrum: the washout scenario (visible blind at first, thermal fading later)"
"$tool" simulate --scenario washout --seed 1 --out "$out/washout"
"$tool" estimate --dataset "$out/washout" --mode ekf --static_init auto --out "$out/washout_ekf"

step "Done. Outputs:"
find "$out" -maxdepth 2 -type f \( -name '*.tum' -o -name '*.csv' -o -name '*.yaml' -o -name '*.html' -o -name '*.png' \) \
  -not -path '*/imu0/*' -not -path '*/vo*/*' -not -path '*/state_groundtruth_estimate0/*' | sort | sed "s|^$root/||"
