# The default model's voices (sourced by scripts/train/ict_model.sh and fitted_windows.sh):
# `voices`, the split's 17 (10 training voices in 5 languages, then 3 English and 4
# French/German/Japanese/Spanish voices that only validate and test), and `extra`, the 24
# training voices made apart (the split file's last train lines; none has a held-out
# voice's accent).
voices="en-us,en-us+f3,en-gb+m3,en-gb-x-rp+f2,en-us+m7,en-gb-scotland+f4,fr-fr+m1,de+f2,es+m2,ja+f1"
voices="$voices,en-029+m4,en-us-nyc+f5,en-gb-x-gbclan+m2,fr-be+f4,de+m5,ja+m3,es-419+f3"
extra="en-us+m1,en-us+f2,en-us+klatt,en-us+Andy,en-us+m3,en-gb+f1,en-gb+m5,en-gb+klatt3"
extra="$extra,en-gb+Annie,en-gb-x-rp+m2,en-gb-x-rp+klatt2,en-gb-x-rp+f5,en-gb-scotland+m6"
extra="$extra,en-gb-scotland+klatt4,en-gb-x-gbcwmd+m4,en-gb-x-gbcwmd+f2,en-gb-x-gbcwmd+klatt"
extra="$extra,fr-fr+f2,fr-fr+m3,de+m1,de+klatt,es+f1,es+m6,ja+m2"
