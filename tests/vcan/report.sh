# Pass/fail bookkeeping shared by the bash tests in tests/vcan/ (sourced).
# ok NAME; bad NAME [FILE...] shows the files, indented, so that a failure
# is debuggable from the CI log; the caller prints "$passed passed, $failed failed".
passed=0
failed=0
ok() { passed=$((passed + 1)); echo "ok   - $1"; }
bad() {
    failed=$((failed + 1))
    echo "FAIL - $1"
    shift
    local f
    for f in "$@"; do
        [ -e "$f" ] || continue
        echo "  --- $(basename "$f"):"
        sed 's/^/  | /' "$f" | head -n 30
    done
}
