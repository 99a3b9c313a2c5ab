# The merge step of a sharded run: apply it once the Indexed Job has completed, e.g.
#   kubectl wait --for=condition=complete job/vfaug-shards --timeout=6h && kubectl apply -f vfaug-merge.yaml
# `vfaug merge` refuses a missing, duplicated or foreign shard, so a partial run cannot slip
# through; the result is /data/run/merged/dataset.mcap, the file an unsharded run writes.
apiVersion: batch/v1
kind: Job
metadata:
  name: vfaug-merge
spec:
  backoffLimit: 1
  template:
    metadata:
      labels:
        app: vfaug-merge
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: ghcr.io/example/vfaug:latest
          command: [/bin/sh, -c]
          args:
            - vfaug merge /data/run/shard-* --out /data/run/merged --workers 2 --quiet --json && vfaug verify /data/run/merged
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              memory: 2Gi
          volumeMounts:
            - name: data
              mountPath: /data
            - name: dshm
              mountPath: /dev/shm
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: vfaug-data
        - name: dshm
          emptyDir:
            medium: Memory
            sizeLimit: 256Mi
