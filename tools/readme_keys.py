#!/usr/bin/python3
"""Replace the scene key reference in README.md (between the BEGIN/END KEYS markers) with
the output of `nervesim keys`, so the documentation is generated from the parser's schema.
With --check, exit 1 if the README is out of date instead of rewriting it."""
import subprocess
import sys

BEGIN, END = "<!-- BEGIN KEYS (make docs) -->", "<!-- END KEYS -->"


def main():
    args = [a for a in sys.argv[1:] if a != "--check"]
    readme, exe = args[0], args[1]
    keys = subprocess.run([exe, "keys"], check=True, capture_output=True, text=True).stdout
    text = open(readme, encoding="utf-8").read()
    if BEGIN not in text or END not in text:
        sys.exit(f"{readme}: markers {BEGIN} ... {END} not found")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    new = head + BEGIN + "\n" + keys.strip("\n") + "\n" + END + tail
    if "--check" in sys.argv:
        if new != text:
            sys.exit(f"{readme}: scene key reference is out of date; run `make docs`")
        return
    if new != text:
        open(readme, "w", encoding="utf-8").write(new)
        print(f"updated {readme}")


if __name__ == "__main__":
    main()
