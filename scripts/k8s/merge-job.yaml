# Merges the shards of scripts/k8s/indexed-job.yaml into /out/ur5.mcap (docs/cluster.md).
# Not run on a cluster here (the tests only parse it). Kubernetes has no dependency between
# Jobs: apply this once the Indexed Job is complete,
#
#   kubectl wait --for=condition=complete job/wsmap-ur5 --timeout=2h
#   kubectl apply -f scripts/k8s/merge-job.yaml
#
# `wsmap merge` refuses a missing or incomplete shard (exit 2); add `--partial` to the command
# to merge what there is (after a deadline stopped some shards).
apiVersion: batch/v1
kind: Job
metadata:
  name: wsmap-ur5-merge
spec:
  completions: 1
  parallelism: 1
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: wsmap:latest
          command:
            - wsmap
            - merge
            - /out/ur5.shard-0-of-8.mcap
            - /out/ur5.shard-1-of-8.mcap
            - /out/ur5.shard-2-of-8.mcap
            - /out/ur5.shard-3-of-8.mcap
            - /out/ur5.shard-4-of-8.mcap
            - /out/ur5.shard-5-of-8.mcap
            - /out/ur5.shard-6-of-8.mcap
            - /out/ur5.shard-7-of-8.mcap
            - -o
            - /out/ur5.mcap
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
          volumeMounts:
            - name: out
              mountPath: /out
      volumes:
        - name: out
          persistentVolumeClaim:
            claimName: wsmap-out
