# A sharded vfaug run as a Kubernetes Indexed Job: pod i generates shard i of `completions`
# (vfaug reads JOB_COMPLETION_INDEX and VFAUG_SHARD_COUNT, which must equal `completions`) into
# the shared volume; then vfaug-merge.yaml merges them. See deploy/README.md.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: vfaug-data
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 10Gi
---
apiVersion: v1
kind: ConfigMap
metadata:
  name: vfaug-job
data:
  # The run's configuration (every field optional; `vfaug default-config` prints them all).
  job.toml: |
    [run]
    seed = 0
    [dataset]
    demos = 200
    rollouts = 500
---
apiVersion: batch/v1
kind: Job
metadata:
  name: vfaug-shards
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  maxFailedIndexes: 0
  # A run that has not finished in 6 h is stuck, not slow (the default dataset takes minutes);
  # the finished Job and its pods go after a day.
  activeDeadlineSeconds: 21600
  ttlSecondsAfterFinished: 86400
  podFailurePolicy:
    rules:
      # Exit 2 is a configuration or usage error: the same on every retry and every index.
      - action: FailJob
        onExitCodes:
          containerName: shard
          operator: In
          values: [2]
      # A preempted or evicted pod (SIGTERM: vfaug exits 130 and leaves no partial file) is
      # rescheduled without using up a retry; the shard is recomputed, the same bytes.
      - action: Ignore
        onPodConditions:
          - type: DisruptionTarget
            status: "True"
  template:
    metadata:
      labels:
        app: vfaug-shard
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
        - name: shard
          # A released tag, never :latest (pin the digest, @sha256:…, for a reproducible run).
          image: ghcr.io/example/vfaug:0.1.0
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: [ALL]
          command: [vfaug]
          args:
            - generate
            - --config=/etc/vfaug/job.toml
            - --out=/data/run/shard-$(JOB_COMPLETION_INDEX)
            - --workers=4
            - --force
            - --quiet
            - --json
          env:
            - name: VFAUG_SHARD_COUNT
              value: "8"
          resources:
            requests:
              cpu: "4"
              memory: 2Gi
            limits:
              # The /dev/shm emptyDir below is memory and counts against this limit.
              memory: 3Gi
          volumeMounts:
            - name: data
              mountPath: /data
            - name: job
              mountPath: /etc/vfaug
              readOnly: true
            # iceoryx2 keeps the pool's channels in /dev/shm: up to 0.71 MiB a worker plus
            # 64 KiB, checked before the pool starts; 256 MiB is headroom.
            - name: dshm
              mountPath: /dev/shm
            # The root filesystem is read-only: iceoryx2's service and node files go here.
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
        - name: data
          persistentVolumeClaim:
            claimName: vfaug-data
        - name: job
          configMap:
            name: vfaug-job
        - name: dshm
          emptyDir:
            medium: Memory
            sizeLimit: 256Mi
