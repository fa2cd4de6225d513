#!/bin/bash
# usage: cmpdirs.sh DIRA DIRB : each run's collisions / separation / clearance / goal side by side
for f in $1/r*.txt; do b=$(basename $f); s=${b#r}; s=${s%.txt}
  g() { grep -o "$2 *[-0-9.a-z]*" $1 2>/dev/null | awk '{print $2}'; }
  printf "%5s  A: c=%s sep=%-7s cl=%-7s goal=%-4s | B: c=%s sep=%-7s cl=%-7s goal=%-4s\n" $s "$(g $f collisions)" "$(g $f min_separation_m)" "$(g $f min_clearance_m)" "$(g $f reached_goal)" "$(g $2/$b collisions)" "$(g $2/$b min_separation_m)" "$(g $2/$b min_clearance_m)" "$(g $2/$b reached_goal)"
done
