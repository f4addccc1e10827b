# Sourced by the sweep scripts: `reference_size ESPELHO REFERENCE.exr` prints the
# reference image's width and height ("128 128"), as `espelho metrics` reads them.
reference_size() {
    python3 -c "
import json,subprocess,sys
r=json.loads(subprocess.run([sys.argv[1],'metrics',sys.argv[2],sys.argv[2]],capture_output=True).stdout)
print(r['width'], r['height'])" "$1" "$2"
}
