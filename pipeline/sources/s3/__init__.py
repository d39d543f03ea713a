"""The ``s3`` source: the client (:mod:`.client`), what to fetch (:mod:`.plan`), fetching it resumably and
verified (:mod:`.transfer`), and the two put together with the manifest (:mod:`.source`)."""
