# Pipeline stages. Each stage runs a `tactilegcn` subcommand that reads params.yaml.
# Paths come from params.yaml through DVC's ${...} templating.
stages:
  download:
    # Only the checksums (data.files) define the data; the source URL is transport and is not a
    # dependency, so TACTILEGCN_DATA_URL or a changed mirror never reruns anything.
    cmd: tactilegcn download
    params:
      - data.files
      - data.raw_dir
    outs:
      - ${data.raw_dir}
  graphs:
    cmd: tactilegcn graphs
    deps:
      - ${data.raw_dir}
      - src/tactilegcn/graphs.py
      - src/tactilegcn/schema.py
      - src/tactilegcn/sensor.py
      - src/tactilegcn/resources
    params:
      - data.files
      - graph.manual_symmetric
      - graph.knn_axes
      - graph.cache_ks
      - graph.root
    outs:
      - ${graph.root}
