# A wsmap map job as a Kubernetes Indexed Job: one shard per completion index (docs/cluster.md).
# Written against the batch/v1 API but not run on a cluster here (the tests only parse it).
#
#   kubectl apply -f scripts/k8s/indexed-job.yaml
#   kubectl wait --for=condition=complete job/wsmap-ur5 --timeout=2h
#   kubectl apply -f scripts/k8s/merge-job.yaml
#
# Pod K (JOB_COMPLETION_INDEX=K, set by Kubernetes) runs `wsmap run JOB --shard auto --shards 8`,
# rows [K·len/8, (K+1)·len/8) of the job, into /out/ur5.shard-K-of-8.mcap on the shared volume.
# To change the shard count, change `completions`, `parallelism`, `--shards` and the shard list
# of merge-job.yaml together. The image is yours to build: wsmap on PATH and this repository's
# data/ at /opt/wsmap/data (or the job and mechanism files of your own).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: wsmap-out
spec:
  # Every pod of the Job, on any node, and then the merge Job write or read it.
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 10Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: wsmap-ur5
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  # A failed shard is run again (wsmap's output is deterministic; a rerun writes the same file).
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      # At activeDeadlineSeconds, eviction or preemption the pod gets SIGTERM: wsmap writes the
      # configurations evaluated so far (complete = false) and exits 143 within the grace period.
      terminationGracePeriodSeconds: 60
      containers:
        - name: wsmap
          image: wsmap:latest
          # Exec form: wsmap is PID 1 and receives the SIGTERM itself. $(JOB_COMPLETION_INDEX) is
          # expanded by Kubernetes from the variable it sets in the container.
          command:
            - wsmap
            - run
            - /opt/wsmap/data/jobs/ur5.toml
            - --shard
            - auto
            - --shards
            - "8"
            - --threads
            - "4"
            - --quiet
            - -o
            - /out/ur5.shard-$(JOB_COMPLETION_INDEX)-of-8.mcap
          # A CPU limit is a quota, not an affinity: give wsmap the thread count it pays for.
          resources:
            requests:
              cpu: "4"
              memory: 256Mi
            limits:
              cpu: "4"
              memory: 2Gi
          volumeMounts:
            - name: out
              mountPath: /out
      volumes:
        - name: out
          persistentVolumeClaim:
            claimName: wsmap-out
