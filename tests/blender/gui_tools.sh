#!/bin/bash
# Usage: gui_tools.sh STATE.json SHOT_DIR [SCRIPT.py]
# Inside the chroot under xvfb-run: start Blender with SCRIPT.py (default
# gui_tools.py; gui_posed.py uses it too) and perform the input actions it
# requests (xdotool), one at a time:
#   drag   {path}: press at path[0], move through the rest, release
#   key_then_path {key, path, click}: mouse at path[0], key, move, [click]
#   key_then_clicks {key, points}: mouse at points[0], key, click each point
#   key    {key, [at]}: mouse at `at` (default the viewport), key
#   hover  {path}: move through path, rest there
# then a screenshot when the request names a `shot`, and STATE.done<id>.
set -u
STATE=${1:-/tmp/ce_gui_tools.json}
SHOTS=${2:-/tmp}
SCRIPT=${3:-gui_tools.py}
rm -f "$STATE" "$STATE".done* "$STATE.quit"
blender --factory-startup --python "$(dirname "$0")/$SCRIPT" -- "$STATE" > "$STATE.log" 2>&1 &
BPID=$!
for i in $(seq 1 100); do xdotool search --name "Blender" >/dev/null 2>&1 && break; sleep 0.2; done
sleep 1.5; xdotool mousemove 300 860 click 1; sleep 0.5
q() { python3 -c "import json,sys; d=json.load(open('$STATE')); r=d.get('request') or {}; print(eval(sys.argv[1]))" "$1" 2>/dev/null; }
for i in $(seq 1 1200); do
  sleep 0.25
  [ -s "$STATE" ] || continue
  step=$(q "d['step']")
  case "$step" in done|error) break;; esac
  id=$(q "r.get('id', 0)")
  [ "$id" = "0" ] && continue
  [ -e "$STATE.done$id" ] && continue
  kind=$(q "r['kind']")
  case "$kind" in
    drag)
      read -r X Y < <(q "' '.join(map(str, r['path'][0]))")
      xdotool mousemove $X $Y; sleep 0.4; xdotool mousedown 1; sleep 0.2
      for p in $(q "' '.join('%d,%d' % tuple(p) for p in r['path'][1:])"); do
        xdotool mousemove ${p%,*} ${p#*,}; sleep 0.25
      done
      xdotool mouseup 1; sleep 1.5;;
    key_then_path)
      read -r X Y < <(q "' '.join(map(str, r['path'][0]))")
      xdotool mousemove $X $Y; sleep 0.5; xdotool key $(q "r['key']"); sleep 0.8
      for p in $(q "' '.join('%d,%d' % tuple(p) for p in r['path'][1:])"); do
        xdotool mousemove ${p%,*} ${p#*,}; sleep 0.4
      done
      [ "$(q "r.get('click', False)")" = "True" ] && { sleep 0.5; xdotool click 1; }
      sleep 1.5;;
    key_then_clicks)
      read -r X Y < <(q "' '.join(map(str, r['points'][0]))")
      xdotool mousemove $X $Y; sleep 0.5; xdotool key $(q "r['key']"); sleep 0.8
      for p in $(q "' '.join('%d,%d' % tuple(p) for p in r['points'])"); do
        xdotool mousemove ${p%,*} ${p#*,}; sleep 0.5; xdotool click 1; sleep 1.0
      done
      sleep 1.5;;
    key)
      read -r X Y < <(q "' '.join(map(str, r.get('at', [600, 450])))")
      xdotool mousemove $X $Y; sleep 0.3; xdotool key $(q "r['key']"); sleep 1.5;;
    hover)
      for p in $(q "' '.join('%d,%d' % tuple(p) for p in r['path'])"); do
        xdotool mousemove ${p%,*} ${p#*,}; sleep 0.4
      done
      sleep 1.0;;
    *)
      sleep 1.5;;
  esac
  shot=$(q "r.get('shot') or ''")
  [ -n "$shot" ] && import -window root "$SHOTS/$shot"
  touch "$STATE.done$id"
done
touch "$STATE.quit"
for i in $(seq 1 50); do kill -0 $BPID 2>/dev/null || break; sleep 0.2; done
kill -0 $BPID 2>/dev/null && kill $BPID
cat "$STATE"
