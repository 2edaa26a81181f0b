#!/bin/bash
# Usage: gui_solve.sh STATE.json SHOT.png
# Inside the chroot under xvfb-run: start Blender with gui_solve.py, press
# Esc when the script asks for it, take a screenshot mid-solve, quit.
set -u
STATE=${1:-/tmp/ce_gui_state.json}
SHOT=${2:-/tmp/ce_gui_solve.png}
rm -f "$STATE" "$STATE.quit"
blender --factory-startup --python "$(dirname "$0")/gui_solve.py" -- "$STATE" > "$STATE.log" 2>&1 &
BPID=$!
# dismiss the splash screen with a click on the timeline as soon as the window is up
for i in $(seq 1 100); do xdotool search --name "Blender" >/dev/null 2>&1 && break; sleep 0.2; done
sleep 1.5; xdotool mousemove 300 860 click 1; sleep 0.5
st() { python3 -c "import json,sys; d=json.load(open('$STATE')); print(eval(sys.argv[1]))" "$1" 2>/dev/null; }
shot=0
for i in $(seq 1 900); do
  sleep 0.2
  [ -s "$STATE" ] || continue
  ph=$(st "d['phase']")
  if [ "$ph" = "live" ] && [ $shot = 0 ] && [ "$(st "len(d['samples'])")" -ge 3 ]; then
    import -window root "$SHOT"; shot=1
  fi
  if [ "$ph" = "cancel" ] && [ "$(st "d.get('ready_for_escape', False)")" = "True" ]; then
    xdotool mousemove 700 500; sleep 0.3; xdotool key Escape; sleep 1
  fi
  case "$ph" in done|error|timeout_*) break;; esac
done
touch "$STATE.quit"
for i in $(seq 1 50); do kill -0 $BPID 2>/dev/null || break; sleep 0.2; done
kill -0 $BPID 2>/dev/null && kill $BPID
cat "$STATE"
