# openapi-python-client settings for this contract:
#   openapi-python-client generate --path openapi/flightrisk.json --config openapi/python-client.yaml
# The generator reads JSON and bytes only by the media types it knows; PNG images are bytes.
content_type_overrides:
  image/png: application/octet-stream
