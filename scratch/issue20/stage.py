"""Stage only the hunks of FILE whose text contains any of the given substrings.
usage: stage.py FILE SUBSTR... (run in the repo)"""
import subprocess, sys
f, keys = sys.argv[1], sys.argv[2:]
diff = subprocess.run(["git", "diff", "-U3", "--", f], capture_output=True, text=True, check=True).stdout
lines = diff.splitlines(keepends=True)
head, hunks, cur = [], [], None
for ln in lines:
    if ln.startswith("@@"):
        cur = [ln]; hunks.append(cur)
    elif cur is None:
        head.append(ln)
    else:
        cur.append(ln)
chosen = [h for h in hunks if any(k in "".join(h) for k in keys)]
if not chosen:
    sys.exit("no hunk matched")
patch = "".join(head) + "".join("".join(h) for h in chosen)
subprocess.run(["git", "apply", "--cached", "--recount", "-"], input=patch, text=True, check=True)
print(f"{f}: staged {len(chosen)} of {len(hunks)} hunks")
