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
  activeDeadlineSeconds: 21600
  ttlSecondsAfterFinished: 86400
  podFailurePolicy:
    rules:
      # A refused shard set (missing, duplicated, foreign) or a bad flag fails the same again.
      - action: FailJob
        onExitCodes:
          containerName: merge
          operator: NotIn
          values: [0, 130]
      - action: Ignore
        onPodConditions:
          - type: DisruptionTarget
            status: "True"
  template:
    metadata:
      labels:
        app: vfaug-merge
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: merge
          image: ghcr.io/example/vfaug:0.1.0
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: [ALL]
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
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
        - name: data
          persistentVolumeClaim:
            claimName: vfaug-data
        - name: dshm
          emptyDir:
            medium: Memory
            sizeLimit: 256Mi
