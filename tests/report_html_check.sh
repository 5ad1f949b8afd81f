#!/bin/sh
# report_html_check.sh REPORT.html ARTEFACT_DIR [ALT] - render the report in headless Chromium (Debian
# package 'chromium'; no npm, no network): every image must load (naturalWidth > 0), with ALT
# given an image whose alt text starts with ALT must be there and rendered (loaded, decoded, at
# least 100 x 100 pixels), the page must
# fetch nothing but data: URIs, and the console must stay empty.  Keeps ARTEFACT_DIR/report.png
# (screenshot) and the DOM/log files.  Exit 0 pass, 1 fail, 77 skip (no chromium).
set -u
html=$1
art=$2
need=${3:-}
case "$need" in *[\&\#\"\\]*) echo "FAIL: ALT must not hold & # \" or a backslash"; exit 1 ;; esac
chrome=$(command -v chromium || command -v chromium-browser || true)
if [ -z "$chrome" ]; then
  echo "SKIP: headless Chromium not found; install the Debian package 'chromium' to run this test"
  exit 77
fi
if [ ! -s "$html" ]; then
  echo "FAIL: $html does not exist (test_report_run writes it)"
  exit 1
fi
rm -rf "$art"
mkdir -p "$art"
profile=$(mktemp -d "${TMPDIR:-/tmp}/bcs-chromium.XXXXXX")
trap 'rm -rf "$profile"' EXIT INT TERM
# Test copy: the page's Content-Security-Policy also admits this one inline verdict script (the
# product page has no scripts).  Everything else stays forbidden, so a network fetch would be a
# CSP violation on the console.
verdict='<script>window.addEventListener("load",function(){var im=document.images,bad=[];for(var i=0;i<im.length;i++){if(!im[i].complete||im[i].naturalWidth===0)bad.push(im[i].alt);}var ext=performance.getEntriesByType("resource").map(function(r){return r.name;}).filter(function(n){return n.indexOf("data:")!==0;});var need="@NEED@",found=(need==="");for(var k=0;k<im.length;k++){if(need!==""){if(im[k].alt.indexOf(need)===0){if(im[k].complete){if(im[k].naturalWidth>=100){if(im[k].naturalHeight>=100)found=true;}}}}}var ok=found;if(im.length===0)ok=false;if(bad.length>0)ok=false;if(ext.length>0)ok=false;var d=document.createElement("div");d.id="bcs-verdict";d.textContent=(ok?"BCSPASS":"BCSFAIL")+" images="+im.length+" bad=["+bad.join("|")+"] external=["+ext.join("|")+"] need=["+need+(found?"] rendered":"] MISSING");document.body.appendChild(d);});</script>'
# (no '&', '#' or backslash in the script: it is a sed replacement)
verdict=$(printf '%s' "$verdict" | sed "s#@NEED@#${need}#")
sed -e "s#style-src 'unsafe-inline'#style-src 'unsafe-inline'; script-src 'unsafe-inline'#" \
    -e "s#</body>#${verdict}</body>#" "$html" > "$art/check.html"
flags="--headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking
 --disable-component-update --disable-sync --disable-extensions --enable-logging=stderr --v=0
 --user-data-dir=$profile"
# shellcheck disable=SC2086
timeout 120 "$chrome" $flags --virtual-time-budget=10000 --dump-dom "file://$(realpath "$art/check.html")" \
  > "$art/dom.html" 2> "$art/chromium_dom.log"
rc=$?
if [ $rc -ne 0 ]; then
  echo "FAIL: chromium --dump-dom exited with $rc (see $art/chromium_dom.log)"
  tail -20 "$art/chromium_dom.log"
  exit 1
fi
v=$(grep -o 'id="bcs-verdict">[^<]*' "$art/dom.html" | sed 's/.*">//')
echo "verdict: ${v:-none}"
status=0
case "$v" in
  BCSPASS*) ;;
  *) echo "FAIL: not every image loaded, a required image (ALT '$need') is missing or not rendered, or the page fetched something (verdict '${v:-missing}')"; status=1 ;;
esac
if grep -q 'CONSOLE' "$art/chromium_dom.log"; then
  echo "FAIL: console messages:"
  grep 'CONSOLE' "$art/chromium_dom.log"
  status=1
fi
# shellcheck disable=SC2086
timeout 120 "$chrome" $flags --hide-scrollbars --window-size=1200,5200 --screenshot="$art/report.png" \
  "file://$(realpath "$html")" > "$art/chromium_shot.log" 2>&1
if [ ! -s "$art/report.png" ]; then
  echo "FAIL: no screenshot written (see $art/chromium_shot.log)"
  status=1
else
  echo "screenshot: $art/report.png ($(wc -c < "$art/report.png") bytes)"
fi
exit $status
