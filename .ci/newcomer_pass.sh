#!/usr/bin/env bash
# The newcomer pass: wrong input to every README command group, from a fresh folder. Each must exit 2
# with one `iartec: error:` line last on stderr, no traceback, and leave its output path absent.
# Exit status 1 when any command misbehaves. Run by .ci/run after the tests.
set -u
W=$(mktemp -d); trap 'rm -rf "$W"' EXIT; cd "$W"
echo '{"terrains":["tile"],"map":[[0,0],[0,0]],"cell":0.5,"origin":[-2,-1]}' > offmap.json
echo 'not json' > bad.json
printf 't,x\n0,0\n' > bad.csv
printf 'x,y\n0,0\n' > onept.csv
mkdir -p emptydir folder_out
python -c "import numpy as np; np.save('cost.npy', np.ones((8,8)))"
echo "abc" > text.npy
python - <<'PY'
import numpy as np, os
for c, f in (("grass", 3.0), ("tile", 17.0)):
    for r in range(2):
        os.makedirs(f"short/{c}", exist_ok=True)
        t = np.arange(800) / 100.0
        np.savetxt(f"short/{c}/run_{r:02d}.csv", np.c_[t, np.sin(2 * np.pi * f * t) + 0.1 * np.random.default_rng(r).standard_normal(800)],
                   delimiter=",", header="t,vib", comments="", fmt="%.6g")
    os.makedirs(f"photos/{c}", exist_ok=True)
    open(f"photos/{c}/x.jpg", "w").write("not an image")
PY
n=0; bad=0
check() {  # check OUTPUT_PATH -- command...
  local out="$1"; shift; shift
  n=$((n+1))
  "$@" > o.txt 2> e.txt; rc=$?
  last=$(grep -v "warp" e.txt | tail -1)
  if [ $rc -ne 2 ] || grep -q Traceback e.txt o.txt || [[ "$last" != "iartec: error:"* ]] || { [ "$out" != "-" ] && [ -e "$out" ]; }; then
    bad=$((bad+1)); echo "BAD rc=$rc: $* :: $last"; grep -A3 Traceback e.txt | head -5
  else echo "ok: ${last:0:150}"; fi
}
check run.csv -- iartec sim walk --terrain sand --soil nosuch.json --seconds 4 --out run.csv
check run.csv -- iartec sim walk --world offmap.json --seconds 1 --out run.csv
check run.csv -- iartec sim walk --world bad.json --seconds 1 --out run.csv
check run.csv -- iartec sim walk --terrain lava --seconds 1 --out run.csv
check - -- iartec sim walk --terrain sand --seconds 1 --out folder_out
check run.csv -- iartec sim walk --terrain sand --gaits nosuch.json --seconds 1 --out run.csv
check walks -- iartec sim batch --n 0 --terrains tile --seconds 1 --out walks
check walks -- iartec sim batch --n 2 --terrains tile,lava --seconds 1 --out walks
check walks -- iartec sim batch --n 2 --terrains tile --seconds 1 --out walks --processes 2 --process-id 5 --coordinator localhost:4711
check soil.json -- iartec tune soil bad.csv --out soil.json
check soil.json -- iartec tune soil nosuch.csv --out soil.json
check mtcn.json -- iartec tune lambda --out mtcn.json --train 0
check gaits.json -- iartec tune gait --terrains tile,lava --out gaits.json
check - -- iartec mission --scenario default --mtcn nosuch.json
check - -- iartec mission --scenario default --gaits bad.json
check - -- iartec mission --world offmap.json
check iartec-demo -- iartec demo --soil mud
check re.csv -- iartec soil experiment RE99 --soil dry_sand --out re.csv
check re.csv -- iartec soil experiment RE44 --soil dry_sand --noise -1 --out re.csv
check fit.json -- iartec soil fit bad.csv --object S60 --out fit.json
check fit.json -- iartec soil fit nosuch.csv --object S60 --out fit.json
check pred.csv -- iartec soil predict bad.json --log bad.csv --out pred.csv
check pred.csv -- iartec soil predict S60F_nothing --log bad.csv --out pred.csv
check pred.csv -- iartec soil predict S60F_lete_sand --log bad.csv --object Q7 --out pred.csv
check chain.yaml -- iartec classify proprio cv emptydir --out cvout
check cvout -- iartec classify proprio cv nosuchdir --out cvout
check model -- iartec classify proprio train emptydir --out model
check - -- iartec classify proprio eval nosuch.npz emptydir
check selout -- iartec classify proprio select emptydir --out selout
check - -- iartec classify proprio novelty short
check - -- iartec classify proprio novelty emptydir --quantile 2
check model -- iartec classify proprio train short --reject 2 --out model
check folder_out.json -- iartec classify proprio train short --out folder_out
check selout -- iartec classify proprio select short --spec cnn --out selout
check cvout -- iartec classify proprio cv short --protocol borealtc --out cvout
check - -- iartec classify proprio cv short --out bad.csv
check vm.json -- iartec classify visual train photos --out vm
check gaits.json -- iartec tune gait --terrains tile --screen 0 --out gaits.json
check vm -- iartec classify visual train emptydir --out vm
check vm -- iartec classify visual train emptydir --out vm --views -3
check - -- iartec classify visual eval nosuch emptydir
check mos -- iartec classify visual mosaic emptydir --n 2 --out mos
check lab.png -- iartec classify visual segment nosuch bad.json --out lab.png
check - -- iartec classify visual eval-seg nosuch emptydir emptydir
check vm.json -- iartec classify visual train photos --out vm --reject 1.5
check - -- iartec classify visual novelty photos
check - -- iartec classify visual novelty emptydir --quantile 0
check board.png -- iartec camera board --out board.png --pattern 2x2
check cam.json -- iartec camera calibrate emptydir --out cam.json
check T.npy -- iartec plan solve text.npy --goal 1,1 --out T.npy
check T.npy -- iartec plan solve cost.npy --goal 99,99 --out T.npy
check T.npy -- iartec plan solve cost.npy --goal 1,1 --out T.npy --path-from 1,x
check f.png -- iartec plan follow onept.csv --start 0,0,0 --plot f.png
check f.png -- iartec plan follow nosuch.csv --start 0,0,0 --plot f.png
echo "newcomer pass: $n commands, $bad misbehaved"
[ "$bad" -eq 0 ]
