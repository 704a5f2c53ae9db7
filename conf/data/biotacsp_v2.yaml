# biotacsp-stability-set-v2 at a pinned upstream commit. The checksums are the data's identity;
# base_url and mirrors are only transport, tried in order: base_url, then each local folder of
# mirrors (relative to the project root) that exists; TACTILEGCN_DATA_URL (an http(s) URL or a
# local folder) replaces them all. docs/reproduce.md, "The data".
# rows/stable/slip/objects are the paper's dataset table, checked on every download.
base_url: https://raw.githubusercontent.com/3dperceptionlab/biotacsp-stability-set-v2/50245a427e522bbe476039b203a408767195e065
raw_dir: data/raw
mirrors: [../shared/biotacsp-stability-set-v2]  # beside the checkout, as CI lays it out
retries: 4
backoff_s: 1.0
timeout_s: 60
files:
  - {name: bts3v2_palm_down.csv, split: train, orientation: palm_down, rows: 1276, stable: 667, slip: 609, objects: 41, sha256: 7abe522411416909f6c71adc37eabc17d3ee62bed5073da1297757bea951715f}
  - {name: bts3v2_palm_side.csv, split: train, orientation: palm_side, rows: 1273, stable: 603, slip: 670, objects: 41, sha256: 79d8ce7220317f9df4061a2b983eb62bdaae56e2b4428a69a7d3369de2457a87}
  - {name: bts3v2_palm_45.csv, split: train, orientation: palm_45, rows: 2133, stable: 1058, slip: 1075, objects: 41, sha256: 6e94f40cd6d4e33fd53fb0a3179c948d0144b57d325d7e8761365d6c4c0ae4cb}
  - {name: bts3v2_palm_down_test.csv, split: test, orientation: palm_down, rows: 316, stable: 153, slip: 163, objects: 10, sha256: e38555bc8381b7151b1d0c507141d35b06b02ec7efbdabaaa92007e205bf9c44}
  - {name: bts3v2_palm_side_test.csv, split: test, orientation: palm_side, rows: 322, stable: 157, slip: 165, objects: 10, sha256: 763da1d8512f33d2cbe3d7444691fe689b5517b8ee29a30c92dad7d567e1c3ef}
  - {name: bts3v2_palm_45_test.csv, split: test, orientation: palm_45, rows: 511, stable: 250, slip: 261, objects: 10, sha256: a9f42a68e6fee3153ae15833ba81180444e9cc46d238a7b191af2d7509b18678}
