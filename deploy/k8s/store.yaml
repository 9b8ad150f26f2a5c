# The shared snapshot store every replica mounts (ptsil-server --store /store): it must be
# ReadWriteMany (NFSv4, CephFS, Azure Files, EFS, Filestore, ...), and support flock (NFSv4 maps
# it to its byte-range locks), which the replicas use so that two of them never ingest one name.
# Size: a snapshot takes about 80 bytes per point (points + umbrellas; the index is rebuilt on
# load), so 200 GiB holds about 2.5·10^9 points.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: ptsil-store
  labels:
    app.kubernetes.io/name: ptsil
spec:
  accessModes: ["ReadWriteMany"]
  # storageClassName: nfs-client   # a class of your cluster that offers ReadWriteMany
  resources:
    requests:
      storage: 200Gi
